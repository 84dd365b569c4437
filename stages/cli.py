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
_status = {"code": 0, "failed": 0, "ok": 0, "skipped": 0}


PATH_KEYS = ("input", "output_dir", "hydra.run.dir", "hydra.sweep.dir", "dataset.path",
             "extrapolate.polygon_file", "smooth.indices_file")


def _quote_paths(args: list[str]) -> list[str]:
    """Quote the values of path overrides that Hydra's override grammar would misread
    (spaces, parentheses, commas, quotes, non-ASCII...): ``input=my scan (2).ply``.

    In a multirun (``-m``), ``input=a.ply,b.ply`` is Hydra's sweep over two meshes: the
    value is split at its commas into paths (:func:`_split_paths`, so that a file whose
    own name has a comma stays whole) and each is quoted.  Before, the whole list was
    quoted as one path and the sweep ran one job on a file that does not exist."""
    import re
    multirun = any(a in ("-m", "--multirun") for a in args)
    out = []
    for a in args:
        k, sep, v = a.partition("=")
        if sep and k.lstrip("+~") in PATH_KEYS and v and v[0] not in "'\"" \
                and not re.fullmatch(r"[A-Za-z0-9_./:@%+-]*", v) and "${" not in v:
            parts = _split_paths(v) if multirun and k.lstrip("+~") == "input" else [v]
            a = f"{k}={','.join(_quote(x) for x in parts)}"
        out.append(a)
    return out


def _split_paths(v: str) -> list[str]:
    """The paths of a comma-separated ``input=`` sweep value: at each comma a path ends
    unless joining the next pieces makes the name of an existing file (``scan, part
    1.ply``); a value that is one existing file stays whole."""
    if Path(v).is_file() or "," not in v:
        return [v]
    pieces = v.split(",")
    out, i = [], 0
    while i < len(pieces):  # a few pieces: the sweep's meshes
        j = next((j for j in range(len(pieces), i, -1) if Path(",".join(pieces[i:j])).is_file()), i + 1)
        out.append(",".join(pieces[i:j]))
        i = j
    return [x for x in out if x]


def _progress() -> str:
    """``[k/N] `` in a sweep (the job's number, the sweep's size), else ``""``."""
    import os
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode
        hc = HydraConfig.get()
        if hc.mode != RunMode.MULTIRUN:
            return ""
        total = os.environ.get("DDE_SWEEP_SIZE")
        return f"[{hc.job.num + 1}/{total}] " if total else f"[job {hc.job.num}] "
    except Exception:  # outside Hydra
        return ""


def _done(out_dir: Path) -> bool:
    """A run directory that holds a successful report and its output mesh."""
    import json
    try:
        rep = json.loads((out_dir / "report.json").read_text())
    except (OSError, ValueError):
        return False
    out = rep.get("output", {}).get("path")
    return rep.get("status") == "ok" and bool(out) and Path(out).is_file()


def _quote(f) -> str:
    """A path as a quoted Hydra override value, taken literally: ``${`` is escaped, so a
    file named ``scan_${oc.env:HOME}.ply`` is never interpolated (no code from data).

    The escapes follow the two parsers the value goes through.  Hydra's override grammar
    keeps a backslash as it is unless it precedes a quote: the backslashes before an
    inner quote (escaped as ``\\'``) and before the closing one are doubled.  OmegaConf
    reads ``\\${`` as a literal ``${`` and ``\\\\`` before it as one backslash: the
    backslashes before a ``${`` are doubled and one more escapes it.  Every other
    backslash (``back\\slash.ply``) stays single; doubling it, as before, named a file
    that does not exist."""
    import re
    s = re.sub(r"(\\*)\$\{", lambda m: 2 * m.group(1) + "\\${", str(f))
    s = re.sub(r"(\\*)'", lambda m: 2 * m.group(1) + "\\'", s)
    s = re.sub(r"(\\+)$", lambda m: 2 * m.group(1), s)
    return "'" + s + "'"


def _folder_inputs(args: list[str]) -> list[str]:
    """``dataset=folder``: the meshes of ``dataset.path`` (``dataset.glob``, ``;``-separated
    patterns; ``dataset.recursive``), sorted, as one ``input=`` sweep override."""
    from dde.errors import ConfigError
    kv = {a.split("=", 1)[0].lstrip("+"): a.split("=", 1)[1] for a in args if "=" in a}
    path = kv.get("dataset.path")
    if not path:
        raise ConfigError("dataset=folder needs dataset.path=<folder>")
    root = Path(path.strip("'\""))
    if not root.is_dir():
        raise ConfigError(f"dataset.path: no such folder: {root}")
    pats = [p for p in kv.get("dataset.glob", "*.ply;*.obj;*.off;*.stl").strip("'\"").split(";") if p]
    rec = kv.get("dataset.recursive", "false").lower() in ("true", "1", "yes")
    files = sorted({f for p in pats for f in (root.rglob(p) if rec else root.glob(p)) if f.is_file()})
    if not files:
        raise ConfigError(f"dataset.path: no mesh matches {pats} in {root}")
    import os
    os.environ["DDE_SWEEP_SIZE"] = str(len(files))  # for the jobs' progress lines
    return [a for a in args if not a.startswith("input=")] + ["input=" + ",".join(_quote(f) for f in files)]



def _stem(path) -> str:
    """The input's file stem for run-directory names, with anything but letters, digits,
    ``. - _`` and spaces made ``_`` (a resolver's result could otherwise be interpolated
    again, and a name must not leave its folder)."""
    import re
    if path is None or str(path) in ("", "???", "None"):
        return "run"
    return re.sub(r"[^\w.\- ]", "_", Path(str(path)).stem) or "run"


def register_resolvers() -> None:
    if not OmegaConf.has_resolver("stem"):
        OmegaConf.register_new_resolver("stem", _stem)


def task(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig
    from .pipeline import run_pipeline

    out_dir = Path(HydraConfig.get().runtime.output_dir)
    if cfg.get("resume", False) and _done(out_dir):
        _status["skipped"] += 1
        (out_dir / ".skipped").write_text("resume: a successful report was already here\n")
        print(f"skipped (resume): {cfg.get('input')} -> {out_dir}")
        return
    try:
        report = run_pipeline(cfg, out_dir)
    except DDEError as exc:
        _status["failed"] += 1
        _status["code"] = max(_status["code"], exc.exit_code)
        print(f"{_progress()}failed: {cfg.get('input')}", flush=True)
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
    print(f"{_progress()}filled {filled} of {total} holes in {report['seconds_total']:.2f} s")
    print(f"repaired mesh: {report['output']['path']}")
    tex = report["output"].get("texture")
    if tex and not tex.get("written"):
        print(f"note: {tex['note']}")
    print(f"report:        {out_dir / 'report.json'}")


def _check_run_dirs(args: list[str]) -> None:
    """A run or sweep directory given on the command line that exists and is not a
    directory (the input file itself, say) is an error on one line, before Hydra tries
    to create it."""
    from dde.errors import OutputError
    for a in args:
        k, sep, v = a.partition("=")
        if sep and k.lstrip("+~") in ("output_dir", "hydra.run.dir", "hydra.sweep.dir") and "${" not in v:
            p = Path(v.strip("'\""))
            if p.exists() and not p.is_dir():
                raise OutputError(f"{k} is an existing file, not a directory: outputs are written into a "
                                  "run directory", str(p))


def main(argv: list[str] | None = None) -> int:
    """Console entry point; returns the exit status."""
    import hydra

    register_resolvers()
    args = list(sys.argv[1:] if argv is None else argv)
    # configs/ holds the config groups next to pipeline.yaml
    if not any(a.startswith("hydra.searchpath") for a in args):
        args.append(f"hydra.searchpath=[file://{CONFIG_DIR}]")
    try:
        _check_run_dirs(args)
    except DDEError as exc:
        print(f"dde-pipeline: error: {exc}", file=sys.stderr)
        return exc.exit_code
    args = _quote_paths(args)
    multirun = any(a in ("-m", "--multirun") for a in args)
    if "dataset=folder" in args:
        try:
            args = _folder_inputs(args)
        except DDEError as exc:
            print(f"dde-pipeline: error: {exc}", file=sys.stderr)
            return exc.exit_code
        if not multirun:
            args.insert(0, "--multirun")
            multirun = True
    if any(a.startswith("hydra/launcher=") and not a.endswith("=basic") for a in args):
        import os  # parallel jobs: one BLAS thread each, or they fight over the cores
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(var, "1")
    sweep_dir = None
    if multirun:  # a known sweep folder, for the summary at the end
        given = [a for a in args if a.startswith("hydra.sweep.dir=")]
        if given:
            sweep_dir = Path(given[-1].split("=", 1)[1])
        else:
            import time
            sweep_dir = Path("multirun") / time.strftime("%Y-%m-%d_%H-%M-%S")
            args.append(f"hydra.sweep.dir={sweep_dir}")
    sys.argv = [sys.argv[0]] + args
    app = hydra.main(version_base="1.3", config_path=str(ROOT), config_name="pipeline")(task)
    try:
        app()
    except SystemExit as exc:  # hydra exits on config errors and --help
        return int(exc.code or 0)
    if sweep_dir is not None:
        return _sweep_summary(sweep_dir)
    return _status["code"]


def _sweep_summary(sweep_dir: Path) -> int:
    """After a multirun (jobs may have run in other processes): count the reports, write
    the batch summary (:mod:`stages.aggregate`), print one line; 1 if a job failed."""
    from .aggregate import aggregate
    skipped = list(sweep_dir.rglob(".skipped"))
    for s in skipped:  # the markers of this sweep's resumed jobs
        s.unlink()
    try:
        res = aggregate(sweep_dir)
    except Exception as exc:  # the summary must not hide the jobs' results
        print(f"dde-pipeline: could not summarize {sweep_dir}: {exc}", file=sys.stderr)
        return 1
    ok = res["ok"] - len(skipped)
    print(f"sweep: {ok} ok, {res['failed']} failed, {len(skipped)} skipped (resume); "
          f"summary: {sweep_dir / 'summary.md'}")
    return 1 if res["failed"] else 0


def entry() -> None:
    sys.exit(main())


if __name__ == "__main__":
    entry()
