#!/usr/bin/env python3
"""This stage in the middle of an Open3D reconstruction.

    python scripts/example_open3d_reconstruction.py [--mesh data/bunny_5k_holes.ply] [--out DIR]

1. Sample a point cloud (with normals) from a real scan, as a scanner would give it.
2. Reconstruct a surface with Open3D's screened Poisson reconstruction, and trim it
   where the point density is low: the result has holes and ragged borders, as a real
   reconstruction does.
3. Repair it with :func:`stages.api.repair` (in memory; ``--out`` also writes the run),
   and print what the report says.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def reconstruct(mesh_path: Path, points: int = 30000, depth: int = 7, trim_quantile: float = 0.06):
    import open3d as o3d
    src = o3d.io.read_triangle_mesh(str(mesh_path))
    src.compute_vertex_normals()
    o3d.utility.random.seed(0)  # deterministic sampling
    pcd = src.sample_points_uniformly(points)
    rec, dens = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pcd, depth=depth, n_threads=1)
    dens = np.asarray(dens)
    rec.remove_vertices_by_mask(dens < np.quantile(dens, trim_quantile))  # trim: holes and borders
    rec.remove_unreferenced_vertices()
    return rec


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mesh", default=str(ROOT / "data" / "bunny_5k_holes.ply"))
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    from stages.api import repair
    from dde.topology import boundary_loops
    import open3d as o3d
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    rec = reconstruct(Path(args.mesh))
    F = np.asarray(rec.triangles)
    print(f"reconstructed: {len(rec.vertices)} vertices, {len(F)} faces, "
          f"{len(boundary_loops(F.astype(np.int64), len(rec.vertices)))} boundary loops")
    repaired, report = repair(rec, ["holes.max_hole_perimeter_rel_diag=0.5"], output_dir=args.out)
    m = report["metrics"]
    print(f"repaired: {len(repaired.vertices)} vertices, {len(repaired.triangles)} faces; "
          f"holes filled {m['holes_filled']} of {m['holes_to_fill']}; "
          f"boundary loops left {m['topology']['boundary_loops']} (the borders); "
          f"new-face distortion {m['conformal_distortion_new_faces']['mean']:.3f} mean; "
          f"Hausdorff to the reconstruction {m['distance_to_input']['hausdorff_rel_diag'] * 100:.2f} % of the diagonal")
    return 0


if __name__ == "__main__":
    sys.exit(main())
