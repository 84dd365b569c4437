#!/usr/bin/env python3
"""Which charts DDE fills holes in: one global chart per component, or per-hole rings.

    python scripts/bench_chart_choice.py [-k 8] [--radii 0.05 0.1] [--out benchmarks]
    python scripts/bench_chart_choice.py --variant "default:" --variant "area x4:fill.area_scale=4" \
        --out outputs/area_scale      # any other configurations, the first one the reference

The cut-hole cases of ``bench_accuracy.py`` (every mesh of ``accuracy_cases``, ``k`` seeds
per mesh and radius: more than the accuracy table's 3, so that a change of a few per cent
is not one case's luck) filled by DDE alone under each chart configuration of
:data:`VARIANTS`.  For each: the geometric mean over the cases of the ratio of its RMS
distance (ground truth -> fill) to the first variant's, per mesh and overall, with the
median RMS per mesh and radius, the valid results and the median time of the fill
(charts, dde and merge stages).  The variants run in turn on each case, so the time
ratios are taken under the same load.  Writes ``charts_accuracy.md`` and ``.json``.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

import bench_accuracy as ba  # noqa: E402

# (label, pipeline overrides); the first is the reference of the ratios
VARIANTS = [
    ("global (<= 20000 faces), rings 3", ["charts=auto", "charts.global_max_faces=20000"]),
    ("per-hole, rings 3 (default)", ["charts=auto"]),
    ("per-hole, rings 5", ["charts=auto", "charts.ring_width_edges=5", "charts.max_ring_width_edges=8"]),
    ("per-hole, rings 8", ["charts=auto", "charts.ring_width_edges=8", "charts.max_ring_width_edges=12"]),
]


def new_face_distortion(state) -> np.ndarray:
    """σmax/σmin of the map from each fill's parameterization to its new faces (1:
    conformal; what a texture mapped through it would be stretched by), as the metrics
    stage reports it (:func:`stages.metrics.fill_distortions`)."""
    from stages.metrics import fill_distortions

    out = [d[nold:] for d, nold in fill_distortions(state)]
    return np.concatenate(out) if out else np.zeros(0)


def run(cases, variants) -> list[dict]:
    rows = []
    for c in cases:  # one iteration per case; the variants in turn on it
        for label, ov in variants:
            info: dict = {}
            V, F, mask, sec, err = ba.dde_fill(c.V_holed, c.F_holed, c.holes, tuple(ov), info=info)
            rec = {"case": c.name, "mesh": c.mesh, "radius_rel": c.radius_rel, "variant": label,
                   "seconds": sec, "error": err}
            if V is not None:
                m = ba.am.measure(c, V, F, new_face_mask=mask, seconds=sec)
                rec.update({k: m[k] for k in ("gt_to_fill_rms_permille", "valid", "new_vertices")})
                d = new_face_distortion(info["state"])
                d = d[np.isfinite(d)]
                if d.size:
                    rec.update({"distortion_mean": float(d.mean()), "distortion_max": float(d.max())})
            rows.append(rec)
            print(f"{c.name:28s} {label:34s} rms={rec.get('gt_to_fill_rms_permille', float('nan')):8.3f}‰ "
                  f"valid={rec.get('valid')} t={sec * 1e3:.1f} ms", flush=True)
    return rows


def summarize(rows, variants) -> dict:
    labels = [v[0] for v in variants]
    by = {(r["case"], r["variant"]): r for r in rows}
    cases = sorted({r["case"] for r in rows})
    meshes = sorted({r["mesh"] for r in rows})
    ref = labels[0]

    def ok(r):
        return r is not None and r.get("valid") and r.get("gt_to_fill_rms_permille", 0) > 0

    out = {"variants": labels, "geomean_ratio": {}, "median_rms": {}, "valid": {}, "median_ms": {}}
    for lab in labels:
        per = {}
        for c in cases:
            a, b = by.get((c, ref)), by.get((c, lab))
            if ok(a) and ok(b):
                per.setdefault(a["mesh"], []).append(np.log(b["gt_to_fill_rms_permille"] / a["gt_to_fill_rms_permille"]))
        allr = [x for v in per.values() for x in v]
        out["geomean_ratio"][lab] = {"all": float(np.exp(np.mean(allr))) if allr else None, "cases": len(allr),
                                     **{m: float(np.exp(np.mean(per[m]))) for m in meshes if m in per}}
        mine = [r for r in rows if r["variant"] == lab]
        out["valid"][lab] = [int(sum(bool(r.get("valid")) for r in mine)), len(mine)]
        out["median_ms"][lab] = float(1e3 * np.median([r["seconds"] for r in mine]))
        dm = [r["distortion_mean"] for r in mine if "distortion_mean" in r]
        dx = [r["distortion_max"] for r in mine if "distortion_max" in r]
        out.setdefault("distortion", {})[lab] = {
            "median_of_means": float(np.median(dm)) if dm else None,
            "median_of_max": float(np.median(dx)) if dx else None,
            "p90_of_max": float(np.percentile(dx, 90)) if dx else None, "cases": len(dx)}
        out["median_rms"][lab] = {
            f"{m} {rad:g}": float(np.median([r.get("gt_to_fill_rms_permille", np.nan) for r in mine
                                             if r["mesh"] == m and r["radius_rel"] == rad]))
            for m in meshes for rad in sorted({r["radius_rel"] for r in rows})}
    return out


def markdown(s, meta, title="Chart choice for hole filling: global or per-hole charts") -> str:
    labels = s["variants"]
    meshes = [k for k in s["geomean_ratio"][labels[0]] if k not in ("all", "cases")]
    L = [f"# {title}", "",
         f"Produced by `{meta['command']}` on {meta['platform']} ({meta['cpus']} CPUs), {meta['date']}.", "",
         "DDE alone on the cut holes of `bench_accuracy.py`; the ratio is the geometric mean over the cases of "
         f"the RMS distance (ground truth → fill) to that of **{labels[0]}** (below 1: closer to the ground truth). "
         "Time: the median of the fill (charts, dde and merge stages), the variants in turn on each case. "
         "Distortion: σmax/σmin of the map from the chart's parameter space to the new faces (1: conformal; "
         "the stretch of a texture mapped through the parameterization), per case its mean and its maximum "
         "over the new faces, then the median over the cases (and the 90th percentile of the maxima).", "",
         "| variant | all | " + " | ".join(meshes) + " | valid | median time (ms) | distortion: mean | max | max p90 |",
         "|---|---|" + "---|" * len(meshes) + "---|---|---|---|---|"]
    for lab in labels:
        g = s["geomean_ratio"][lab]
        dd = s.get("distortion", {}).get(lab, {})
        f = lambda x: "–" if x is None else f"{x:.3f}"  # noqa: E731
        L.append(f"| {lab} | {g['all']:.3f} ({g['cases']}) | " + " | ".join(f"{g.get(m, float('nan')):.3f}" for m in meshes)
                 + f" | {s['valid'][lab][0]}/{s['valid'][lab][1]} | {s['median_ms'][lab]:.1f} | "
                 + f"{f(dd.get('median_of_means'))} | {f(dd.get('median_of_max'))} | {f(dd.get('p90_of_max'))} |")
    L += ["", "## Median RMS distance, ground truth → fill (‰)", "",
          "| mesh radius | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for key in s["median_rms"][labels[0]]:
        L.append(f"| {key} | " + " | ".join(f"{s['median_rms'][lab][key]:.3f}" for lab in labels) + " |")
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-k", type=int, default=8, help="seeds per mesh and radius")
    ap.add_argument("--radii", nargs="+", type=float, default=[0.05, 0.10])
    ap.add_argument("--meshes", nargs="*", default=None)
    ap.add_argument("--variant", action="append", default=None, metavar="LABEL:OVERRIDE,OVERRIDE",
                    help="a configuration to compare instead of the chart variants (repeatable; the first is the "
                         "reference), e.g. 'area x4:fill.area_scale=4'")
    ap.add_argument("--out", default=str(ROOT / "benchmarks"))
    a = ap.parse_args(argv)
    variants = VARIANTS
    if a.variant:
        variants = []
        for v in a.variant:
            label, _, ov = v.partition(":")
            variants.append((label.strip(), [o.strip() for o in ov.split(",") if o.strip()]))
    if not ba.ac.bo.SHARED.exists():
        print(f"{ba.ac.bo.SHARED} is not available", file=sys.stderr)
        return 2
    cases = ba.ac.make_cases(a.meshes, radii=tuple(a.radii), k=a.k, virtual=[])
    print(f"{len(cases)} cases, {len(variants)} variants", flush=True)
    rows = run(cases, variants)
    s = summarize(rows, variants)
    meta = {"command": "python scripts/bench_chart_choice.py " + " ".join(sys.argv[1:] if argv is None else argv),
            "platform": platform.platform(), "cpus": __import__("os").cpu_count(),
            "date": time.strftime("%Y-%m-%d %H:%M")}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    text = markdown(s, meta) if variants is VARIANTS else markdown(s, meta, "Configurations compared on the cut holes")
    (out / "charts_accuracy.md").write_text(text)
    (out / "charts_accuracy.json").write_text(json.dumps({"meta": meta, "summary": s, "rows": rows}, indent=1,
                                                         default=float))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
