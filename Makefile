# Two commands:  make run  (set up, repair the demo scan)  |  make test  (set up, run the tests)
PYTHON ?= python3
BIN := .venv/bin

.PHONY: setup run test test-ray test-browser bench clean
setup:
	@bash scripts/setup.sh $(PYTHON)

run: setup
	$(BIN)/dde-pipeline input=data/bunny_5k_holes.ply output_dir=outputs/demo

test: setup  # also the optional cvxopt backend (GPL-3): installed here for its tests, never by `make run`
	@$(BIN)/python -c "import cvxopt" 2>/dev/null || $(BIN)/python -m pip install -q -e ".[cvxopt]"
	$(BIN)/python -m pytest

test-ray: setup  # the Ray launcher is large: an extra, tested here (make test skips its test)
	$(BIN)/python -m pip install -q -e ".[ray]"
	$(BIN)/python -m pytest tests/test_batch.py

test-browser: setup  # the border editor's tests with a real headless Chromium (Debian's package)
	@command -v chromium >/dev/null 2>&1 || { if [ "$$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq chromium; \
	  else echo "install Chromium: sudo apt-get install -y chromium" >&2; exit 1; fi; }
	$(BIN)/python -m pytest tests/test_edit.py

bench: setup
	$(BIN)/python scripts/bench_pipeline.py

clean:
	rm -rf outputs multirun .pytest_cache
