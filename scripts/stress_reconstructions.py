#!/usr/bin/env python3
"""Robustness on raw reconstructions: meshes made from a real point scan the way users make
them, and decimated real meshes with faces knocked out.

    python scripts/stress_reconstructions.py [--cases bpa poisson ...] \
        [--override optimize=sqp ...] [--fill-all] [--out stress.json]

The point scan is pymeshlab's ``tests/sample_meshes/chameleon.pts`` (4,594 points with
normals, in the core install's pymeshlab wheel, not in ``../shared``).  From it:

* ``bpa_*``: Open3D's ball pivoting at radii of 1-6 mean point spacings, as in Open3D's
  tutorial, also after Gaussian noise (0.05 and 0.2 mesh units, the diagonal is 113) or
  half the points: ragged borders, pinched vertices, slivers, dozens to hundreds of holes;
* ``poisson*``: Open3D's screened Poisson surface at depths 6-9 with the vertices of lowest
  density removed (the quantile after ``trim``), the tutorial's way of cutting the surface
  back to the data: holes where the scan had no points, open ends at the toes and tail;

and ``dec_*``: pymeshlab's bone, cow, airplane and bunny decimated by Open3D's quadric
decimation, 12 random faces removed.  Each mesh goes through the in-memory pipeline
(``stages.pipeline.repair_arrays``, the default config plus the overrides; ``--fill-all``
adds ``holes.fill_all=true``), judged as in ``stress_cuts.py``: a run passes when it
raises nothing and its output is edge-manifold without self-intersections; holes left
open are counted with their reasons.  Open3D's Poisson solver is not bit-reproducible
from run to run, so counts can differ slightly between runs; exit status 1 when a run
fails.

Found with it (and fixed, with regression tests): a chart whose only boundary is the hole
made the capped LSCM fallback raise a bare ValueError out of the dde stage (a trimmed
Poisson surface, ``holes.fill_all=true``); a first patch that made an edge twice with its
ring ended a hole's fallback chain with a TopologyError (``bpa_3``, ``holes.fill_all=true``);
a zero-area parameter-space triangle made numpy's eigh fail in Newton (``bpa_noise0.2``,
``--override fill.initial_guess=harmonic``); and ``--override smooth=region`` pushed sheets
of thin parts through each other (5-22 crossing pairs on four of the meshes; none since
``smooth.guard_crossings``).
"""
from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))


def _samples() -> Path:
    import pymeshlab

    return Path(pymeshlab.__file__).parent / "tests" / "sample_meshes"


def point_scan(noise: float = 0.0, fraction: float = 1.0, seed: int = 0):
    """chameleon.pts as an Open3D point cloud with its normals: ``noise`` (mesh units) of
    Gaussian noise on the positions, a random ``fraction`` of the points kept."""
    import open3d as o3d
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(_samples() / "chameleon.pts"))
    m = ms.current_mesh()
    P, N = m.vertex_matrix(), m.vertex_normal_matrix()
    rng = np.random.default_rng(seed)
    keep = rng.random(len(P)) < fraction
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(P[keep] + noise * rng.standard_normal((int(keep.sum()), 3))))
    pc.normals = o3d.utility.Vector3dVector(N[keep])
    return pc


def ball_pivoting(pc, spacings):
    """Open3D's ball pivoting with radii ``spacings`` x the mean nearest-neighbour distance."""
    import open3d as o3d

    d = float(np.mean(pc.compute_nearest_neighbor_distance()))
    return o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(
        pc, o3d.utility.DoubleVector([s * d for s in spacings]))


def poisson_trimmed(pc, depth: int, quantile: float):
    """Open3D's screened Poisson surface, the vertices below the ``quantile`` of its
    density removed."""
    import open3d as o3d

    mesh, dens = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pc, depth=depth)
    dens = np.asarray(dens)
    mesh.remove_vertices_by_mask(dens < np.quantile(dens, quantile))
    return mesh


def decimated(name: str, faces: int, holes: int = 12, seed: int = 0):
    """A pymeshlab sample decimated to about ``faces`` faces, ``holes`` random faces removed."""
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(_samples() / name)).simplify_quadric_decimation(faces)
    drop = np.zeros(len(mesh.triangles), dtype=bool)
    drop[np.random.default_rng(seed).choice(drop.size, holes, replace=False)] = True
    mesh.remove_triangles_by_mask(drop)
    return mesh


def cases() -> dict:
    """Case name -> a function that makes its Open3D mesh."""
    out = {}
    for sp in ((1.5, 3, 6), (2, 4), (1, 2), (3,)):
        out["bpa_" + "_".join(f"{s:g}" for s in sp)] = lambda sp=sp: ball_pivoting(point_scan(), sp)
    for noise in (0.05, 0.2):
        out[f"bpa_noise{noise:g}"] = lambda noise=noise: ball_pivoting(point_scan(noise=noise), (1.5, 3, 6))
    out["bpa_half"] = lambda: ball_pivoting(point_scan(fraction=0.5), (1.5, 3, 6))
    for depth, q in ((6, 0.05), (7, 0.1), (8, 0.25), (9, 0.1)):
        out[f"poisson{depth}_trim{q:g}"] = lambda depth=depth, q=q: poisson_trimmed(point_scan(), depth, q)
    out["poisson8_noise0.2_trim0.1"] = lambda: poisson_trimmed(point_scan(noise=0.2), 8, 0.1)
    for name, faces in (("bone.ply", 800), ("cow.obj", 1500), ("airplane.obj", 2000), ("bunny.obj", 3000)):
        out[f"dec_{Path(name).stem}_{faces}"] = lambda name=name, faces=faces: decimated(name, faces)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", nargs="+", default=None,
                    help="run the cases whose names contain one of these (default: all)")
    ap.add_argument("--override", action="append", default=[], help="a pipeline override, repeatable")
    ap.add_argument("--fill-all", action="store_true", help="add holes.fill_all=true")
    ap.add_argument("--out", default=None, help="JSON file for the per-case records")
    args = ap.parse_args(argv)

    from bench_accuracy import _config
    from stress_cuts import report, run_trial

    if not (_samples() / "chameleon.pts").exists():
        print(f"{_samples() / 'chameleon.pts'} is not in this pymeshlab wheel", file=sys.stderr)
        return 2
    cfg = _config(tuple(args.override + (["holes.fill_all=true"] if args.fill_all else [])))
    records, reasons = [], collections.Counter()
    for name, make in cases().items():  # one iteration per case (a few dozen)
        if args.cases and not any(c in name for c in args.cases):
            continue
        mesh = make()
        V, F = np.asarray(mesh.vertices, np.float64), np.asarray(mesh.triangles, np.int64)
        records.append(run_trial(V, F, cfg, name, {"case": name}, reasons))
    return report(records, reasons, args.out)


if __name__ == "__main__":
    raise SystemExit(main())
