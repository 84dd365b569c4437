"""One table for a batch: every run's report under a folder (a Hydra multirun).

    python scripts/aggregate.py <multirun_dir> [--out DIR]     (also run after every multirun)

Finds every ``report.json`` under the folder and writes ``summary.csv`` (the flattened
metrics of :mod:`stages.provenance`, one row per run) and ``summary.md`` (one row per
mesh: status, holes filled, new vertices, distortion of the new faces, MES and curvature
energies, distance to the input, time), plus ``summary.png`` (time against size, and the
distribution of the new faces' distortion) into ``--out`` (default: the folder itself).
"""
from __future__ import annotations

import csv
import json
import sys
from pathlib import Path


def collect(folder: Path) -> list:
    rows = []
    for p in sorted(folder.rglob("report.json")):  # one per run
        try:
            rep = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            rows.append({"run": str(p.parent), "status": f"unreadable report: {exc}"})
            continue
        rows.append({"run": str(p.parent.relative_to(folder)), "report": rep})
    return rows


def _g(x, fmt="{:.4g}"):
    try:
        return fmt.format(float(x))
    except (TypeError, ValueError):
        return "–"


def aggregate(folder: Path, out: Path | None = None, plots: bool = True) -> dict:
    """Write ``summary.csv``, ``summary.md`` (and ``summary.png``) for the runs under
    ``folder``; returns ``{"ok", "failed", "runs", "markdown"}``."""
    from .provenance import metrics_row
    folder = Path(folder)
    out = folder if out is None else Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = collect(folder)
    flat = []
    for r in runs:
        row = {"run": r["run"]}
        row.update(metrics_row(r["report"]) if "report" in r else {"status": r["status"]})
        flat.append(row)
    keys = []
    for row in flat:  # the union of the columns, in first-seen order
        keys += [k for k in row if k not in keys]
    with open(out / "summary.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(flat)
    lines = ["| run | input | status | holes filled | new vertices | distortion new (mean / max) | MES before → after | ∫H² before → after | Hausdorff to input (× diag) | time (s) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    ok = failed = 0
    for r in runs:
        rep = r.get("report", {})
        m = rep.get("metrics", {})
        st = rep.get("status", r.get("status"))
        ok += st == "ok"
        failed += st != "ok"
        holes = rep.get("holes", [])
        d = m.get("conformal_distortion_new_faces") or {}
        ce = m.get("curvature_energy") or {}
        err = rep.get("error", {})
        lines.append(f"| {r['run']} | {Path(str(rep.get('input', {}).get('path', ''))).name} | "
                     f"{st}{(': ' + str(err.get('message'))[:60]) if err else ''} | "
                     f"{sum(bool(h.get('filled')) for h in holes)} of {len(holes)} | "
                     f"{sum(int(h.get('new_vertices') or 0) for h in holes)} | {_g(d.get('mean'))} / {_g(d.get('max'))} | "
                     f"{_g((m.get('mes_energy') or {}).get('before'))} → {_g((m.get('mes_energy') or {}).get('after'))} | "
                     f"{_g(ce.get('before'))} → {_g(ce.get('after'))} | "
                     f"{_g((m.get('distance_to_input') or {}).get('hausdorff_rel_diag'))} | {_g(rep.get('seconds_total'), '{:.2f}')} |")
    md = f"# Batch summary: {folder}\n\n{ok} ok, {failed} failed, {len(runs)} runs.\n\n" + "\n".join(lines) + "\n"
    (out / "summary.md").write_text(md, encoding="utf-8")
    if not plots:
        return {"ok": ok, "failed": failed, "runs": len(runs), "markdown": md}
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, axs = plt.subplots(1, 2, figsize=(10, 4))
        xs = [r["report"].get("input", {}).get("vertices") for r in runs if "report" in r]
        ts = [r["report"].get("seconds_total") for r in runs if "report" in r]
        axs[0].loglog([x for x, t in zip(xs, ts) if x and t], [t for x, t in zip(xs, ts) if x and t], "o")
        axs[0].set_xlabel("input vertices")
        axs[0].set_ylabel("time (s)")
        ds = [((r["report"].get("metrics") or {}).get("conformal_distortion_new_faces") or {}).get("mean")
              for r in runs if "report" in r]
        axs[1].hist([d for d in ds if d is not None], bins=20)
        axs[1].set_xlabel("mean distortion of the new faces")
        fig.tight_layout()
        fig.savefig(out / "summary.png", dpi=80)
    except Exception as exc:  # the plots are a bonus
        print(f"no plots: {exc}", file=sys.stderr)
    return {"ok": ok, "failed": failed, "runs": len(runs), "markdown": md}
