"""Provenance of a run: ``manifest.json`` and ``metrics.csv`` in the run directory.

The manifest holds what is needed to get the same result again: the resolved config,
the project's git commit (and whether the tree was dirty), the package versions and
the platform, the sha256 of the input and of every output file, and the seeds (the
pipeline draws no random numbers: there are none).  ``scripts/reproduce.py <run_dir>``
re-runs a run from it and compares.  ``metrics.csv`` is the report flattened into one
row (header + values), for spreadsheets and for ``scripts/aggregate.py``.
"""
from __future__ import annotations

import csv
import io
import os
import subprocess
from pathlib import Path

from .io import sha256, write_json, write_text

ROOT = Path(__file__).resolve().parent.parent
# keys that measure time or memory: they differ between runs by nature
VOLATILE = ("seconds", "time", "peak_rss", "date", "output_dir", "path", "sha256", "traceback", "warnings")


def git_state() -> dict:
    """The commit of the code that ran, when it runs from a git checkout."""
    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10)
        if head.returncode != 0:
            return {"commit": None}
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10)
        return {"commit": head.stdout.strip(), "dirty": bool(dirty.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None}


def write_manifest(out_dir: Path, report: dict) -> Path:
    out_dir = Path(out_dir)
    files = {}
    for p in sorted(out_dir.iterdir()):  # the run's own files (not the manifest itself)
        if p.is_file() and p.name not in ("manifest.json",) and not p.name.startswith("."):
            files[p.name] = sha256(p)
    inp = report.get("input", {})
    man = {"status": report.get("status"), "config": report.get("config"), "git": git_state(),
           "versions": report.get("versions"), "input": {"path": inp.get("path"), "sha256": inp.get("sha256")},
           "outputs": files, "seeds": "none: the pipeline draws no random numbers",
           "command": os.environ.get("DDE_COMMAND")}
    return write_json(out_dir / "manifest.json", man)


def flatten(d, prefix: str = "") -> dict:
    """Nested dicts as ``a.b.c`` keys; short lists of scalars joined with ``;``; other
    lists (per hole, per chart) summarized by their length (``<key>.count``)."""
    if isinstance(d, dict):
        out: dict = {}
        for k, v in d.items():
            out.update(flatten(v, f"{prefix}{k}."))
        return out
    key = prefix[:-1]
    if isinstance(d, list):
        if len(d) <= 16 and all(x is None or isinstance(x, (int, float, str, bool)) for x in d):
            return {key: ";".join("" if x is None else str(x) for x in d)}
        return {f"{key}.count": len(d)}
    return {key: d}


def metrics_row(report: dict) -> dict:
    row = {"status": report.get("status"), "input": report.get("input", {}).get("path"),
           "seconds_total": report.get("seconds_total"), "peak_rss_mb": report.get("peak_rss_mb")}
    holes = report.get("holes", [])
    row.update({"holes": len(holes), "holes_filled": sum(bool(h.get("filled")) for h in holes),
                "new_vertices": sum(int(h.get("new_vertices") or 0) for h in holes)})
    for key in ("metrics", "output", "cleanup", "extrapolation", "smoothing"):
        if key in report and isinstance(report[key], dict):
            for k, v in flatten(report[key]).items():
                if k.startswith("charts") or k.startswith("borders"):
                    continue
                row[f"{key}.{k}"] = v
    for st in report.get("stages", []):
        row[f"seconds.{st['name']}"] = st.get("seconds")
    if "error" in report:
        row["error"] = f"{report['error'].get('type')}: {report['error'].get('message')}"
    return row


def write_metrics_csv(out_dir: Path, report: dict) -> Path:
    row = metrics_row(report)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(row))
    w.writeheader()
    w.writerow(row)
    return write_text(Path(out_dir) / "metrics.csv", buf.getvalue())
