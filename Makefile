# Two commands:  make run  (set up, repair the demo scan)  |  make test  (set up, run the tests)
PYTHON ?= python3
BIN := .venv/bin

.PHONY: setup run test bench clean
setup:
	@bash scripts/setup.sh $(PYTHON)

run: setup
	$(BIN)/dde-pipeline input=data/bunny_5k_holes.ply output_dir=outputs/demo

test: setup
	$(BIN)/python -m pytest

bench: setup
	$(BIN)/python scripts/bench_pipeline.py

clean:
	rm -rf outputs multirun .pytest_cache
