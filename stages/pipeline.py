"""Run the stage chain that ``pipeline.yaml`` lists, timing every stage.

:func:`run_pipeline` is the one entry point used by the CLI and the tests: it takes a
composed config and a run directory, runs the stages in order, and always writes
``report.json`` (with ``status: failed`` and the error when a stage raises).
"""
from __future__ import annotations

import platform
import sys
import time
import traceback
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from dde.errors import ConfigError, DDEError
from . import blend, charts, cleanup, dde as dde_stage, extrapolate, holes, load, merge, metrics, save, smooth
from .validate import check_config
from .io import write_json
from .state import MeshState

STAGES = {
    "load": lambda st, cfg, ctx: load.run(st, cfg.get("load"), path=ctx["input"]),
    "cleanup": lambda st, cfg, ctx: cleanup.run(st, cfg.cleanup),
    "blend": lambda st, cfg, ctx: blend.run(st, cfg, out_dir=ctx["out_dir"]),
    "holes": lambda st, cfg, ctx: holes.run(st, cfg.holes, borders=extrapolate.listed_borders(cfg)),
    "charts": lambda st, cfg, ctx: charts.run(st, cfg.charts),
    "dde": lambda st, cfg, ctx: dde_stage.run(st, cfg),
    "merge": lambda st, cfg, ctx: merge.run(st, cfg.get("merge")),
    "extrapolate": lambda st, cfg, ctx: extrapolate.run(st, cfg, out_dir=ctx["out_dir"]),
    "smooth": lambda st, cfg, ctx: smooth.run(st, cfg),
    "metrics": lambda st, cfg, ctx: metrics.run(st, cfg.get("metrics")),
    "save": lambda st, cfg, ctx: save.run(st, cfg.save, out_dir=ctx["out_dir"]),
}


PACKAGES = ("dde-pipeline", "numpy", "scipy", "open3d", "libigl", "triangle", "hydra-core", "omegaconf",
            "pymeshlab")


def versions(packages=PACKAGES, with_platform: bool = True) -> dict:
    """The Python version, the platform and the versions of ``packages`` (None when not
    installed), for reports and benchmark records."""
    import importlib.metadata as md
    out = {"python": sys.version.split()[0]}
    if with_platform:
        out["platform"] = platform.platform()
    for pkg in packages:
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = None
    return out


def hole_reports(state: MeshState) -> list:
    fills = {hid: (chart, f) for chart, hid, f in state.fills}
    out = []
    for L in state.loops:
        if L.kind != "hole":
            continue
        rec = {"id": L.id, "boundary_edges": L.edges, "perimeter": L.perimeter, "filled": L.filled,
               "chart": L.chart}
        if L.id in fills and L.filled:
            chart, f = fills[L.id]
            rec.update({"chart_strategy": chart.strategy, "parameterization": f.parameterization,
                        "new_vertices": int(f.points.shape[0]),
                        "new_faces": int(f.faces.shape[0]), "target_area_uv": f.target_area,
                        "optimizer": f.optimizer.summary(), "skinny_removal": f.skinny,
                        "refinements": f.refinements, "energy_final": f.energy_final,
                        "texture": L.texture, "fallback": f.fallback or None,
                        "fold_note": f.fold_note or None, "fairness_note": f.fairness_note or None})
        else:
            rec["reason"] = L.reason or "not filled"
        out.append(rec)
    return out


def repair_arrays(V, F, cfg: DictConfig, *, colors=None, normals=None, name: str = "<arrays>"):
    """Run the in-memory stages (cleanup, holes, charts, dde, merge, metrics) on arrays.

    No file is read or written.  ``cfg`` is a composed pipeline config (see
    ``tests/conftest.py:compose``).  Returns ``(state, report)``; ``state.V``, ``state.F``
    are the repaired mesh (old vertices first, unchanged), ``state.new_faces`` marks the
    new faces.  Raises :class:`~dde.errors.DDEError` like the CLI; arrays that are not a
    triangle mesh (:func:`stages.io.checked_arrays`) are an
    :class:`~dde.errors.InvalidMeshError` naming ``name``.
    """
    check_config(cfg)
    from .io import checked_arrays
    V, F, colors, normals = checked_arrays(V, F, name, colors, normals)
    state = MeshState(path=Path(name), V=V, F=F, colors=colors, normals=normals)
    ctx = {"input": name, "out_dir": None}
    report: dict = {"stages": []}
    for stage in [s for s in cfg.chain if s not in ("load", "save")]:  # one iteration per stage
        t0 = time.perf_counter()
        state = STAGES[stage](state, cfg, ctx)
        report["stages"].append({"name": stage, "seconds": time.perf_counter() - t0})
    report.update(state.report)
    report["holes"] = hole_reports(state)
    report["resources"] = resource_report(cfg, report)
    return state, report


def run_pipeline(cfg: DictConfig, out_dir: str | Path) -> dict:
    """Run the configured stages on ``cfg.input``, writing into ``out_dir``.

    Returns the report (also written to ``out_dir/report.json``).  Raises the
    :class:`~dde.errors.DDEError` of a failed stage after writing a failed report.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        from dde.errors import OutputError
        raise OutputError("the run directory is an existing file, not a directory", str(out_dir))
    out_dir.mkdir(parents=True, exist_ok=True)
    report: dict = {"status": "running", "stages": [], "versions": versions()}
    try:
        report["config"] = OmegaConf.to_container(cfg, resolve=True)
    except Exception:
        report["config"] = OmegaConf.to_container(cfg, resolve=False)
    report["config"]["output_dir"] = str(out_dir)
    state = None
    inp = None
    t_all = time.perf_counter()
    try:
        inp = OmegaConf.select(cfg, "input", throw_on_missing=False)
        if inp is None or inp == "???" or OmegaConf.is_missing(cfg, "input"):
            raise ConfigError("no input mesh given: run `dde-pipeline input=<mesh>`")
        report["input"] = {"path": str(inp)}  # the load stage's full record replaces it; a run that
        check_config(cfg)                       # fails before or in it still names its file
        ctx = {"input": str(inp), "out_dir": out_dir}
        for name in cfg.chain:  # one iteration per stage
            if name not in STAGES:
                raise ConfigError(f"unknown stage {name!r} in `chain`; known: {', '.join(STAGES)}")
            t0 = time.perf_counter()
            state = STAGES[name](state, cfg, ctx)
            report["stages"].append({"name": name, "seconds": time.perf_counter() - t0,
                                     "peak_rss_mb": peak_rss_mb()})
            report.update({k: v for k, v in state.report.items() if k not in ("stages",)})
        report["holes"] = hole_reports(state)
        report["status"] = "ok"
    except DDEError as exc:
        if exc.path is None and inp not in (None, "???"):  # every error names the file it is about
            exc.path = str(inp)
        report["status"] = "failed"
        report["error"] = {"type": type(exc).__name__, "message": exc.message, "path": exc.path}
        if state is not None:
            report.update({k: v for k, v in state.report.items() if k not in ("stages",)})
        raise
    except Exception as exc:
        report["status"] = "failed"
        report["error"] = {"type": type(exc).__name__, "message": str(exc), "internal": True,
                           "traceback": traceback.format_exc()}
        raise
    finally:
        report["resources"] = resource_report(cfg, report)
        report["seconds_total"] = time.perf_counter() - t_all
        report["peak_rss_mb"] = peak_rss_mb()
        write_json(out_dir / "report.json", report)
        try:
            from .provenance import write_manifest, write_metrics_csv
            write_manifest(out_dir, report)
            write_metrics_csv(out_dir, report)
            if cfg.get("report_html", True) and report.get("status") == "ok" and state is not None:
                from .report_html import write_report_html
                write_report_html(out_dir, state, report)
        except Exception as exc:  # the report pages never fail a run
            report.setdefault("warnings", []).append(f"report files: {type(exc).__name__}: {exc}")
            write_json(out_dir / "report.json", report)
    return report


def _largest(tree, key: str) -> float:
    """The largest value of ``key`` anywhere in a nested report (0 when absent)."""
    if isinstance(tree, dict):
        own = tree.get(key)
        own = float(own) if isinstance(own, (int, float)) else 0.0
        return max([own] + [_largest(v, key) for k, v in tree.items() if k != key])
    if isinstance(tree, list):
        return max([0.0] + [_largest(v, key) for v in tree])
    return 0.0


def resource_report(cfg: DictConfig, report: dict) -> dict:
    """The resource guards of the run as configured (``optimize.max_memory_gb`` resolved,
    the stages' ``time_budget_s``, ``max_new_vertices``, ``optimize.max_iterations``) and
    what they met: the largest sparse factorization's memory estimate, the holes and
    borders a guard skipped, with their reasons."""
    from .dde import max_memory_gb

    def sel(key):
        return OmegaConf.select(cfg, key, default=None)
    try:
        mem = max_memory_gb(cfg.optimize) if cfg.get("optimize") is not None else None
    except ConfigError:
        mem = None
    guard_words = ("time budget", "max_new_vertices", "ResourceError", "max_memory_gb")
    skipped = [{"hole": h["id"], "reason": h["reason"]} for h in report.get("holes", [])
               if not h.get("filled") and any(w in (h.get("reason") or "") for w in guard_words)]
    skipped += [{"border": b["id"], "reason": b["reason"]}
                for b in (report.get("extrapolation") or {}).get("borders", [])
                if not b.get("extended") and any(w in (b.get("reason") or "") for w in guard_words)]
    return {"max_memory_gb": mem,
            "largest_factorization_estimate_mb": _largest({k: v for k, v in report.items() if k != "config"},
                                                          "memory_estimate_mb"),
            "time_budget_s": {st: sel(f"{st}.time_budget_s") for st in ("blend", "fill", "extrapolate", "smooth")},
            "max_new_vertices": {st: sel(f"{st}.max_new_vertices") for st in ("fill", "extrapolate")},
            "max_iterations": sel("optimize.max_iterations"),
            "skipped": skipped}


def peak_rss_mb() -> float:
    """The process's peak resident memory so far, in MB (MiB; a high-water mark).

    On Linux, ``VmHWM`` of ``/proc/self/status``: the high-water mark of this program's
    own address space.  ``getrusage``'s ``ru_maxrss`` is used elsewhere, and on Linux it
    also keeps the peak of the address space before ``exec``, so a pipeline started by a
    large process (a benchmark holding a 300k-vertex mesh) reported its parent's memory
    (measured: 1.8 GB for a run whose own peak was 0.6 GB)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    import resource
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return float(kb) / 1024.0 if sys.platform != "darwin" else float(kb) / 2**20
