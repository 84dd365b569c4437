#!/usr/bin/env python3
"""The automatic atlas (dde/atlas.py) on real scans, up to 1M faces.

    python scripts/bench_charts.py [--out benchmarks] [--target-chart-faces 20000]

For each mesh: the number of charts, how many are valid (discs with a flip-free map
below the distortion bound), how many needed the SLIM fallback, the largest p95 of the
conformal distortion over the charts, the seam length, the splits, and the time of
``build_atlas`` (seeding, one multi-source Dijkstra, LSCM of every chart, splits).  The
large meshes are real scans subdivided with Open3D's midpoint subdivision (each level
quadruples the faces).  Target of the issue: 1M faces cut in under 30 s on this machine.
Writes ``charts.md`` and ``charts.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
SHARED = Path(os.environ.get("DDE_SHARED_DATA", ROOT.parent / "shared" / "data"))
TARGET_SECONDS_1M = 30.0

CASES = [  # (name, file, subdivision levels)
    ("kitten_genus1", "kitten_genus1.off", 0),
    ("maxplanck_closed", "maxplanck_closed.obj", 0),
    ("screwdriver", "screwdriver.ply", 0),
    ("bunny_zipper", "bunny_zipper.ply", 0),
    ("bunny_zipper x16", "bunny_zipper.ply", 2),
    ("maxplanck_closed x64", "maxplanck_closed.obj", 3),
]


def load(file: str, levels: int):
    import open3d as o3d
    from stages.io import read_mesh
    V, F, _, _ = read_mesh(SHARED / file)
    if levels:
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(F.astype(np.int32)))
        m.remove_unreferenced_vertices()
        m = m.subdivide_midpoint(levels)
        V, F = np.asarray(m.vertices), np.asarray(m.triangles).astype(np.int64)
    used = np.unique(F)
    remap = np.full(len(V), -1)
    remap[used] = np.arange(used.size)
    return V[used], remap[F]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "benchmarks"))
    ap.add_argument("--target-chart-faces", type=int, default=20000)
    ap.add_argument("--max-distortion", type=float, default=4.0)
    args = ap.parse_args(argv)
    if not SHARED.exists():
        print(f"{SHARED} is not available", file=sys.stderr)
        return 2
    from dde.atlas import atlas_report, build_atlas
    from dde.topology import topology_summary
    rows = []
    for name, file, lev in CASES:  # one iteration per mesh
        V, F = load(file, lev)
        t = topology_summary(F, len(V))
        at = build_atlas(V, F, target_chart_faces=args.target_chart_faces,
                         max_conformal_distortion=args.max_distortion)
        r = atlas_report(at, float(np.linalg.norm(np.ptp(V, axis=0))))
        rows.append({"mesh": name, "file": file, "subdivision_levels": lev, "faces": int(len(F)),
                     "genus": t.genus, "boundary_loops": t.boundary_loops, "components": t.components, **r})
        print(f"{name}: {len(F):,} faces, {r['charts']} charts ({r['valid_charts']} valid, {r['slim_charts']} SLIM), "
              f"p95 distortion max {r['distortion_p95_max']}, {r['seconds']:.2f} s", flush=True)
    lines = ["# Automatic atlas (dde/atlas.py)", "",
             f"Produced by `python scripts/bench_charts.py --target-chart-faces {args.target_chart_faces}` on "
             f"{platform.platform()} ({os.cpu_count()} CPUs), {time.strftime('%Y-%m-%d %H:%M')}.", "",
             "| mesh | faces | genus / loops | charts | valid | SLIM fallback | distortion p95 (worst chart / median chart) | max distortion | seam length (× diagonal) | splits | time |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['mesh']} | {r['faces']:,} | {r['genus']} / {r['boundary_loops']} | {r['charts']} | "
                     f"{r['valid_charts']} | {r['slim_charts']} | {r['distortion_p95_max']:.3f} / {r['distortion_p95_median']:.3f} | "
                     f"{r['distortion_max']:.2f} | {r['seam_length_rel_diag']:.2f} | {r['splits']} | {r['seconds']:.2f} s |")
    big = [r for r in rows if r["faces"] >= 1_000_000]
    lines += ["", "## Target", "", "| target | measured | met |", "|---|---|---|"]
    for r in big:
        ok = r["seconds"] < TARGET_SECONDS_1M and r["valid_charts"] == r["charts"]
        lines.append(f"| {r['mesh']}: cut {r['faces']:,} faces into valid charts in < {TARGET_SECONDS_1M:g} s | "
                     f"{r['seconds']:.1f} s, {r['valid_charts']}/{r['charts']} valid | {'yes' if ok else '**no**'} |")
    md = "\n".join(lines) + "\n"
    print()
    print(md)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "charts.md").write_text(md)
    (out / "charts.json").write_text(json.dumps({"rows": rows, "target_seconds_1m": TARGET_SECONDS_1M}, indent=2,
                                                default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
