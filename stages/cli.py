"""The ``dde-pipeline`` command: a Hydra app whose primary config is ``pipeline.yaml``.

    dde-pipeline input=<mesh> [hydra overrides]

Errors that the user can fix (:class:`~dde.errors.DDEError`) are printed on one line,
``dde-pipeline: error: <file>: <problem>``, with exit status 2; ``debug=true`` adds the
traceback.  An unexpected internal error exits with status 1.
"""
from __future__ import annotations

import logging
import sys
import traceback
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from dde.errors import DDEError

ROOT = Path(__file__).resolve().parent.parent
CONFIG_DIR = ROOT / "configs"
log = logging.getLogger("dde")
_status = {"code": 0, "failed": 0, "ok": 0}


def _stem(path) -> str:
    if path is None or str(path) in ("", "???", "None"):
        return "run"
    return Path(str(path)).stem or "run"


def register_resolvers() -> None:
    if not OmegaConf.has_resolver("stem"):
        OmegaConf.register_new_resolver("stem", _stem)


def task(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig
    from .pipeline import run_pipeline

    out_dir = Path(HydraConfig.get().runtime.output_dir)
    try:
        report = run_pipeline(cfg, out_dir)
    except DDEError as exc:
        _status["failed"] += 1
        _status["code"] = max(_status["code"], exc.exit_code)
        print(f"dde-pipeline: error: {exc}", file=sys.stderr)
        if cfg.get("debug", False):
            traceback.print_exc()
        return
    except Exception as exc:  # a bug: say so plainly, keep the traceback behind debug
        _status["failed"] += 1
        _status["code"] = max(_status["code"], 1)
        print(f"dde-pipeline: internal error: {type(exc).__name__}: {exc} "
              f"(report: {out_dir / 'report.json'}; rerun with debug=true for the traceback)", file=sys.stderr)
        if cfg.get("debug", False):
            traceback.print_exc()
        return
    _status["ok"] += 1
    filled = sum(h["filled"] for h in report.get("holes", []))
    total = len(report.get("holes", []))
    print(f"filled {filled} of {total} holes in {report['seconds_total']:.2f} s")
    print(f"repaired mesh: {report['output']['path']}")
    tex = report["output"].get("texture")
    if tex and not tex.get("written"):
        print(f"note: {tex['note']}")
    print(f"report:        {out_dir / 'report.json'}")


def main(argv: list[str] | None = None) -> int:
    """Console entry point; returns the exit status."""
    import hydra

    register_resolvers()
    args = list(sys.argv[1:] if argv is None else argv)
    # configs/ holds the config groups next to pipeline.yaml
    if not any(a.startswith("hydra.searchpath") for a in args):
        args.append(f"hydra.searchpath=[file://{CONFIG_DIR}]")
    sys.argv = [sys.argv[0]] + args
    app = hydra.main(version_base="1.3", config_path=str(ROOT), config_name="pipeline")(task)
    try:
        app()
    except SystemExit as exc:  # hydra exits on config errors and --help
        return int(exc.code or 0)
    return _status["code"]


def entry() -> None:
    sys.exit(main())


if __name__ == "__main__":
    entry()
