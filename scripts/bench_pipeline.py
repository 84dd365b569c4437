#!/usr/bin/env python3
"""Per-stage times of the pipeline, and the dde stage against one sparse factorization.

    python scripts/bench_pipeline.py [--input MESH ...] [--repeat N] [--json PATH]

For every input it runs the full stage chain (Open3D is imported before timing), prints
a table of per-stage wall times (best of --repeat runs), and compares the dde stage
with the time of one SuperLU factorization of each chart's cotangent Laplacian
(summed over the charts): the issue's target is a ratio of at most 10.
Default inputs: bunny_zipper.ply (35k vertices, 5 holes) from ../shared/data, and the
embedded demo scan.  Results go to benchmarks/pipeline.json.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def factorization_floor(state) -> float:
    import scipy.sparse as sp
    import scipy.sparse.linalg as sla
    from dde.laplacian import cotangent_laplacian

    total = 0.0
    for c in state.charts:  # one factorization per chart
        V = state.V[c.vertices]
        L = cotangent_laplacian(V, c.F)
        A = (-L + 1e-8 * sp.eye(L.shape[0])).tocsc()
        t0 = time.perf_counter()
        sla.splu(A)
        total += time.perf_counter() - t0
    return total


def bench(path: Path, repeat: int) -> dict:
    import open3d  # noqa: F401  (import cost is not a stage cost)
    sys.path.insert(0, str(ROOT / "tests"))
    from conftest import compose
    from stages.pipeline import STAGES

    cfg = compose([f"input={path}"])
    best: dict = {}
    floor = None
    charts = None
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as d:
            ctx = {"input": str(path), "out_dir": Path(d)}
            st = None
            for name in cfg.chain:
                t0 = time.perf_counter()
                st = STAGES[name](st, cfg, ctx)
                dt = time.perf_counter() - t0
                best[name] = min(best.get(name, dt), dt)
            f = factorization_floor(st)
            floor = f if floor is None else min(floor, f)
            charts = len(st.charts)
            holes = sum(L.filled for L in st.loops)
            nv = st.n_old_vertices
    total = sum(best.values())
    return {"input": str(path), "vertices": nv, "charts": charts, "holes_filled": holes,
            "stages": best, "total_seconds": total, "factorization_seconds": floor,
            "dde_over_factorization": best["dde"] / floor if floor else None}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--input", nargs="*", type=Path, default=None)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "pipeline.json")
    a = ap.parse_args(argv)
    inputs = a.input or [p for p in (ROOT.parent / "shared" / "data" / "bunny_zipper.ply",
                                     ROOT / "data" / "bunny_5k_holes.ply") if p.exists()]
    rows = [bench(p, a.repeat) for p in inputs]
    names = list(rows[0]["stages"])
    print(f"{'input':28s} " + " ".join(f"{n:>8s}" for n in names) + f" {'total':>8s} {'factor':>8s} {'dde/fac':>8s}")
    for r in rows:
        print(f"{Path(r['input']).name:28s} " + " ".join(f"{r['stages'][n]:8.3f}" for n in names)
              + f" {r['total_seconds']:8.3f} {r['factorization_seconds']:8.4f} {r['dde_over_factorization']:8.2f}")
    print("seconds, best of", a.repeat, "runs; target on bunny_zipper: total < 2 s, dde/fac <= 10")
    a.json.parent.mkdir(parents=True, exist_ok=True)
    a.json.write_text(json.dumps(rows, indent=2) + "\n")
    print("wrote", a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
