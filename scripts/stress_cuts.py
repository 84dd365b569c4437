#!/usr/bin/env python3
"""Robustness under random damage: overlapping balls cut out of real meshes.

    python scripts/stress_cuts.py [--meshes screwdriver kitten ...] [--trials 6] \
        [--max-radius-rel 0.12] [--override charts=global ...] [--out stress.json]

Each trial removes every face with a vertex inside one of 3-29 balls (centres at random
vertices, radii uniform in [0.005, max_radius_rel] x the bounding-box diagonal), so the
holes merge, touch themselves at pinched vertices, cut thin parts and leave islands: what
the geodesic discs of ``bench_accuracy.py`` (single simple loops) never make.  The
in-memory pipeline (``stages.pipeline.repair_arrays``, the default config plus the
overrides) then runs on the damaged mesh.  A trial passes when the run raises nothing
and its output is edge-manifold without self-intersections; holes left open are counted
with their reasons (they are allowed: every closure of some of them crosses the
surface).  Seeds are fixed (``1000 * trial + 7``), so a run is reproducible.  Exit
status 1 when a trial fails.

Found with it (and fixed, with regression tests): a hole loop through a vertex twice
whose lobe turned the other way in parameter space (pymeshfix's StanfordBunny.ply, a
TopologyError that left the hole open), and the last resorts' patch of such a loop
making an edge of four faces, which failed the whole mesh at merge (screwdriver.ply,
trial 3 at 0.12).
"""
from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

DEFAULT_MESHES = ["bunny_zipper", "demosthenes", "face_scan", "kitten", "maxplanck", "screwdriver"]


def damaged(V: np.ndarray, F: np.ndarray, trial: int, max_radius_rel: float):
    """The mesh with the faces at vertices inside the trial's balls removed (unreferenced
    vertices dropped), and the number of balls."""
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    rng = np.random.default_rng(1000 * trial + 7)
    nb = int(rng.integers(3, 30))
    cen = V[rng.integers(0, len(V), nb)]
    rad = rng.uniform(0.005, max_radius_rel, nb) * diag
    inside = np.zeros(len(V), dtype=bool)
    for c, r in zip(cen, rad):  # one iteration per ball (a few dozen)
        inside |= np.einsum("ij,ij->i", V - c, V - c) < r * r
    from bench_optimizers import _compact  # drops the unreferenced vertices, renumbers in order

    Vk, Fk, _ = _compact(V, F[~inside[F].any(axis=1)])
    return Vk, Fk, nb


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--meshes", nargs="+", default=DEFAULT_MESHES,
                    help="accuracy_cases names (../shared/data) or pymeshlab:<file>")
    ap.add_argument("--trials", type=int, default=6, help="damaged copies per mesh (a count)")
    ap.add_argument("--max-radius-rel", type=float, default=0.12,
                    help="largest ball radius, relative to the bounding-box diagonal")
    ap.add_argument("--override", action="append", default=[], help="a pipeline override, repeatable")
    ap.add_argument("--out", default=None, help="JSON file for the per-trial records")
    args = ap.parse_args(argv)

    import accuracy_cases as ac
    from bench_accuracy import _config  # the CLI's composition, as the other benchmarks use it

    cfg = _config(tuple(args.override))
    records, reasons = [], collections.Counter()
    for name in args.meshes:  # one iteration per mesh
        V, F = ac.load_mesh(name)[:2]
        for t in range(args.trials):  # one iteration per damaged copy
            Vd, Fd, nb = damaged(np.asarray(V, float), np.asarray(F, np.int64), t, args.max_radius_rel)
            rec = run_trial(Vd, Fd, cfg, f"{name}#{t}", {"mesh": name, "trial": t, "balls": nb}, reasons)
            records.append(rec)
    return report(records, reasons, args.out)


def run_trial(V: np.ndarray, F: np.ndarray, cfg, name: str, rec: dict, reasons: collections.Counter) -> dict:
    """One run of the in-memory pipeline on ``(V, F)``, as a record: ``ok`` when it raised
    nothing and its output is edge-manifold without self-intersections; the holes left
    open with their reasons (counted in ``reasons`` by their last clause).  Printed as a
    line; an exception is recorded, not raised."""
    from dde.topology import boundary_loops, is_edge_manifold
    from stages.pipeline import repair_arrays

    rec = {**rec, "vertices": int(len(V)), "faces": int(len(F))}
    t0 = time.perf_counter()
    try:
        st, rep = repair_arrays(V, F, cfg, name=name)
    except Exception as exc:  # the failure these scripts look for: recorded, the run goes on
        rec.update(ok=False, error=f"{type(exc).__name__}: {exc}")
        print(f"{name}: FAILED {rec['error'][:300]}")
        return rec
    holes = rep["holes"]
    kinds = collections.Counter(L.kind for L in st.loops)
    si = rep["metrics"]["self_intersections"]["self_intersections"]
    manifold = bool(is_edge_manifold(st.F))
    rec.update(ok=manifold and si == 0, seconds=time.perf_counter() - t0, borders=kinds.get("border", 0),
               holes=len(holes), filled=sum(bool(h["filled"]) for h in holes), edge_manifold=manifold,
               self_intersections=si, output_boundary_loops=len(boundary_loops(st.F, len(st.V))),
               open=[{"edges": h["boundary_edges"], "reason": h.get("reason", "")} for h in holes
                     if not h["filled"]])
    for o in rec["open"]:
        reasons[o["reason"].split("; ")[-1][:120]] += 1
    extra = f"{rec['balls']} balls, " if "balls" in rec else ""
    print(f"{name}: {extra}{rec['filled']}/{rec['holes']} holes filled, {rec['borders']} borders, "
          f"edge-manifold {manifold}, self-intersections {si}, {rec['seconds']:.1f} s")
    return rec


def report(records: list, reasons: collections.Counter, out: str | None) -> int:
    """Print the totals and the commonest reasons, write ``out`` (JSON); exit status 1 when
    a record failed."""
    bad = [r for r in records if not r["ok"]]
    n_holes = sum(r.get("holes", 0) for r in records)
    n_filled = sum(r.get("filled", 0) for r in records)
    print(f"\n{len(records) - len(bad)} of {len(records)} trials passed; {n_filled} of {n_holes} holes filled")
    for why, c in reasons.most_common(8):
        print(f"  open x{c}: ... {why}")
    if out:
        Path(out).write_text(json.dumps({"argv": sys.argv[1:], "records": records}, indent=1, default=str))
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
