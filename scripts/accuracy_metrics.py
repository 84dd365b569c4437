#!/usr/bin/env python3
"""Accuracy of a hole fill against the ground truth of a case (issue 4 item 3).

    python scripts/accuracy_metrics.py [--mesh NAME] [--radius R]   # self-check: a perfect fill

:func:`measure` takes a :class:`accuracy_cases.Case` and a filled mesh
``(V_out, F_out)`` and returns one flat dict:

distances, in ‰ of the case's bbox diagonal (``*_permille``)
    ``gt_to_fill_rms/max``: the ground-truth patch sampled densely (barycentric grid of
    ``samples`` subdivisions per edge, every sample weighted by its triangle's area /
    samples per triangle), distance to the NEW faces of the fill; ``fill_to_gt_rms/max``:
    the new faces sampled the same way, distance to the complete ground-truth mesh.  Both
    are Open3D's exact closest-point query (a BVH, :func:`_closest_on`).  Until
    2026-12-21 the first was ``bench_mesh_independence.distances_to_mesh`` (exact
    distance to the triangles of the 8 nearest samples, an upper bound): the same RMS to
    1e-5 ‰ on 24 peer fills of the shared meshes, but 10-80 s per case once the ground
    truth has a million samples (a 10 % disc of a 340k-vertex scan), and for a flat fill
    far from it (MeshLab's) more than 25 minutes.  ``hausdorff`` is the larger of the two
    maxima.
``normal_deviation_mean_deg`` / ``_max_deg``
    angle between the new face's normal and the ground-truth face normal at the closest
    point of every fill sample (pulled 20 % towards its triangle's centroid so that the
    closest face is well defined), area-weighted; oriented (a flipped fill is off by 180°).
``min_angle_deg`` / ``min_angle_p5_deg``
    the smallest angle of the new triangles (and the 5th percentile of their minimum
    angles).
``self_intersections``
    triangle pairs of the output that intersect (Open3D
    ``TriangleMesh.get_self_intersecting_triangles``) with at least one new face; the
    test runs on the new faces and the old faces whose bounding box meets the fill's.
validity
    ``hole_boundary_edges_left`` (edges of the case's hole loops still on the
    boundary, or gone from the output), ``new_face_boundary_edges``,
    ``open_edges`` (boundary edges of the output that are not border edges of the holed
    mesh, at a vertex of a hole loop or of a new face: what is left open at the holes,
    hole edges a filler split included),
    ``closed_at_holes`` (no open edge), ``edge_manifold`` (no edge with 3+ faces),
    ``oriented`` (no misoriented edge), ``old_faces_missing`` (faces of the holed mesh not
    in the output) and ``old_faces_missing_off_holes`` (those of them without an edge on a
    hole loop: a filler that refines the hole's edges, as MeshLib's subdivision does,
    replaces the one old face along each split edge, which is allowed; one that deletes
    other parts of the mesh is not), ``moved_old_vertices`` and
    ``max_old_displacement_permille``; ``valid`` is closed at the holes, edge-manifold,
    oriented, no old vertex moved, no old face missing off the holes, no
    self-intersection, at least one new face.

The new faces are ``new_face_mask`` when given; otherwise the faces of the output that
are not faces of the holed mesh.  The old vertices are ``V_out[:n_old]`` when ``n_old``
is given or ``V_out`` starts bit-exactly with the holed mesh's vertices; otherwise each
old vertex is matched to its nearest output vertex (a filler that reorders vertices).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from bench_mesh_independence import sample_triangles  # noqa: E402

SAMPLES = 6


def _areas(V, F):
    q = V[F]
    return 0.5 * np.linalg.norm(np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]), axis=1)


def _unit_normals(V, F):
    q = V[F]
    n = np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def _weighted_samples(V, F, n):
    """Samples on every triangle and their weights (area / samples per triangle)."""
    P, tri = sample_triangles(V, F, n)
    per = (n + 1) * (n + 2) // 2
    return P, tri, _areas(V, F)[tri] / per


def _rms(d, w):
    return float(np.sqrt(np.sum(w * d * d) / max(np.sum(w), 1e-300))) if d.size else float("nan")


def _face_keys(F):
    s = np.sort(np.asarray(F, dtype=np.int64), axis=1)
    return s[:, 0] * (1 << 42) + s[:, 1] * (1 << 21) + s[:, 2]


def _edge_keys(E, n):
    E = np.sort(np.asarray(E, dtype=np.int64), axis=1)
    return E[:, 0] * n + E[:, 1]


def _closest_on(V, F):
    """A function ``P -> (distance, triangle)`` to the mesh ``(V, F)``: Open3D's exact
    closest-point query (BVH, float32, coordinates centred on the bbox for precision)."""
    import open3d as o3d

    c = 0.5 * (V.min(0) + V.max(0))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor((V - c).astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))

    def query(P):
        Q = (np.asarray(P) - c).astype(np.float32)
        ans = scene.compute_closest_points(o3d.core.Tensor(Q))
        d = np.linalg.norm(ans["points"].numpy().astype(np.float64) - (np.asarray(P) - c), axis=1)
        return d, ans["primitive_ids"].numpy().astype(np.int64)
    return query


def match_old_vertices(V_holed, V_out, n_old=None):
    """Output index of every old vertex and its displacement: ``(idx, disp, how)``."""
    n = V_holed.shape[0]
    if n_old is not None or (V_out.shape[0] >= n and np.array_equal(V_out[:n], V_holed)):
        k = n if n_old is None else int(n_old)
        if k != n:
            raise ValueError(f"n_old = {k} but the holed mesh has {n} vertices")
        idx = np.arange(n)
        return idx, np.linalg.norm(V_out[:n] - V_holed, axis=1), "prefix"
    from scipy.spatial import cKDTree

    d, idx = cKDTree(V_out).query(V_holed)
    return idx.astype(np.int64), d, "nearest"


def self_intersections(V, F, new_mask) -> dict:
    """Intersecting triangle pairs involving a new face: the pipeline's own metric."""
    from stages.metrics import self_intersections as si

    return si(V, F, new_mask)


def measure(case, V_out, F_out, n_old=None, new_face_mask=None, seconds=None, *, samples: int = SAMPLES,
            only_at_holes: bool = True) -> dict:
    """All metrics of one filled result (see the module docstring); a flat dict.

    With ``only_at_holes`` the new faces that no chain of new faces connects to a hole
    loop of the case (a filler that also closed an outer border or a natural hole) are
    counted in ``new_faces_elsewhere`` and left out of every other figure."""
    from dde.metrics import triangle_min_angles
    from dde.topology import edge_face_counts, unique_edges

    t0 = time.perf_counter()
    V_out = np.asarray(V_out, dtype=np.float64)
    F_out = np.asarray(F_out, dtype=np.int64)
    diag = case.diag
    pm = 1000.0 / diag
    rec: dict = {"case": case.name, "mesh": case.mesh, "kind": case.kind, "radius_rel": case.radius_rel,
                 "seconds": seconds, "vertices_out": int(V_out.shape[0]), "faces_out": int(F_out.shape[0])}
    # old vertices, old faces, new faces
    oidx, disp, how = match_old_vertices(case.V_holed, V_out, n_old)
    tol = 0.0 if how == "prefix" else 1e-9 * diag
    rec.update({"old_vertex_match": how, "moved_old_vertices": int(np.sum(disp > tol)),
                "max_old_displacement_permille": float(disp.max() * pm) if disp.size else 0.0})
    old_in_out = _face_keys(oidx[case.F_holed])
    out_keys = _face_keys(F_out)
    missing = ~np.isin(old_in_out, out_keys)
    rec["old_faces_missing"] = int(np.sum(missing))
    nh = case.V_holed.shape[0]
    hole_e_in = (np.concatenate([np.c_[h, np.roll(h, -1)] for h in case.holes]) if case.holes
                 else np.zeros((0, 2), np.int64))
    Fh = np.asarray(case.F_holed, dtype=np.int64)
    on_hole = np.zeros(Fh.shape[0], dtype=bool)
    hk = _edge_keys(hole_e_in, nh)
    for c in range(3):  # the three edges of every old face
        on_hole |= np.isin(_edge_keys(Fh[:, [c, (c + 1) % 3]], nh), hk)
    rec["old_faces_missing_off_holes"] = int(np.sum(missing & ~on_hole))
    if new_face_mask is None:
        new = ~np.isin(out_keys, old_in_out)
    else:
        new = np.asarray(new_face_mask, dtype=bool)
        if new.shape[0] != F_out.shape[0]:
            raise ValueError("new_face_mask must have one entry per output face")
    # new faces not edge-connected (through new faces) to a hole of the case, e.g. a
    # filled outer border: counted, left out of the accuracy figures
    hole_v = np.zeros(V_out.shape[0], dtype=bool)
    for h in case.holes:
        hole_v[oidx[h]] = True
    if new.any():
        from dde.topology import face_components
        idx = np.nonzero(new)[0]
        _, lab = face_components(F_out[idx], V_out.shape[0])
        touch = np.zeros(lab.max() + 1, dtype=bool)
        touch[lab[hole_v[F_out[idx]].any(axis=1)]] = True
        elsewhere = idx[~touch[lab]]
        rec["new_faces_elsewhere"] = int(elsewhere.size)
        if only_at_holes:
            new = new.copy()
            new[elsewhere] = False
    else:
        rec["new_faces_elsewhere"] = 0
    Fn = F_out[new]
    rec["new_faces"] = int(new.sum())
    rec["new_vertices"] = int(np.setdiff1d(np.unique(Fn), oidx).size) if Fn.size else 0
    # topology of the whole output
    ec = edge_face_counts(F_out)
    rec.update({"edge_manifold": ec["non_manifold_edges"] == 0, "non_manifold_edges": ec["non_manifold_edges"],
                "oriented": ec["misoriented_edges"] == 0, "misoriented_edges": ec["misoriented_edges"],
                "boundary_edges_out": ec["boundary_edges"]})
    E, counts, _ = unique_edges(F_out)
    n = V_out.shape[0]
    ekey = _edge_keys(E, n)
    bkeys = ekey[counts == 1]
    hole_e = np.concatenate([np.c_[oidx[h], oidx[np.roll(h, -1)]] for h in case.holes]) if case.holes \
        else np.zeros((0, 2), np.int64)
    rec["hole_boundary_edges_left"] = int(np.isin(_edge_keys(hole_e, n), bkeys).sum())
    hole_missing = int((~np.isin(_edge_keys(hole_e, n), ekey)).sum())  # not even in the output
    rec["hole_boundary_edges_left"] += hole_missing
    if Fn.size:
        ne = np.r_[Fn[:, [0, 1]], Fn[:, [1, 2]], Fn[:, [2, 0]]]
        rec["new_face_boundary_edges"] = int(np.unique(_edge_keys(ne, n)[np.isin(_edge_keys(ne, n), bkeys)]).size)
    else:
        rec["new_face_boundary_edges"] = 0
    # open edges at the holes: boundary edges of the output, other than the holed mesh's
    # border edges, at a vertex of a hole loop or of a new face counted at the holes (what a
    # filler leaves open elsewhere, e.g. a natural hole it only partly closed, is not counted)
    Eh, ch, _ = unique_edges(Fh)
    border_in = Eh[ch == 1]
    border_in = border_in[~np.isin(_edge_keys(border_in, nh), hk)]
    at = hole_v.copy()
    at[Fn.reshape(-1)] = True
    Eb = E[counts == 1]
    rec["open_edges"] = int(np.sum(~np.isin(bkeys, _edge_keys(oidx[border_in], n)) & at[Eb].any(axis=1)))
    rec["closed_at_holes"] = rec["open_edges"] == 0
    # geometry of the new faces
    if Fn.size:
        ang = triangle_min_angles(V_out, Fn)
        rec.update({"min_angle_deg": float(ang.min()), "min_angle_p5_deg": float(np.percentile(ang, 5)),
                    "new_area_rel_gt": float(_areas(V_out, Fn).sum() / max(_areas(case.gt_V, case.gt_F).sum(), 1e-300))})
        Pg, _, wg = _weighted_samples(case.gt_V, case.gt_F, samples)
        dg, _ = _closest_on(V_out, Fn)(Pg)
        Pf, tf, wf = _weighted_samples(V_out, Fn, samples)
        closest = _closest_on(case.full_V, case.full_F)
        df, _ = closest(Pf)
        rec.update({"gt_to_fill_rms_permille": _rms(dg, wg) * pm, "gt_to_fill_max_permille": float(dg.max()) * pm,
                    "fill_to_gt_rms_permille": _rms(df, wf) * pm, "fill_to_gt_max_permille": float(df.max()) * pm})
        rec["hausdorff_permille"] = max(rec["gt_to_fill_max_permille"], rec["fill_to_gt_max_permille"])
        # normals: samples pulled 20 % towards their triangle's centroid, so that a sample
        # on an edge or a vertex has a well-defined closest ground-truth face
        cen = V_out[Fn].mean(1)[tf]
        _, prim = closest(0.8 * Pf + 0.2 * cen)
        gt_n = _unit_normals(case.full_V, case.full_F)[prim]
        fn = _unit_normals(V_out, Fn)[tf]
        dev = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", gt_n, fn), -1.0, 1.0)))
        rec.update({"normal_deviation_mean_deg": float(np.sum(wf * dev) / max(wf.sum(), 1e-300)),
                    "normal_deviation_max_deg": float(dev.max())})
    else:
        nan = float("nan")
        rec.update({k: nan for k in ("min_angle_deg", "min_angle_p5_deg", "new_area_rel_gt", "gt_to_fill_rms_permille",
                                     "gt_to_fill_max_permille", "fill_to_gt_rms_permille", "fill_to_gt_max_permille",
                                     "hausdorff_permille", "normal_deviation_mean_deg", "normal_deviation_max_deg")})
    rec.update(self_intersections(V_out, F_out, new))
    rec["valid"] = bool(rec["closed_at_holes"] and rec["edge_manifold"] and rec["oriented"]
                        and rec["moved_old_vertices"] == 0 and rec["old_faces_missing_off_holes"] == 0
                        and rec["self_intersections"] == 0 and rec["new_faces"] > 0)
    rec["measure_seconds"] = time.perf_counter() - t0
    return rec


def perfect_fill(case):
    """The ground truth put back: ``(V_out, F_out, n_old)`` with the old vertices first
    (the exact complete mesh for a cut case; for a noisy scan the old vertices keep
    their noise)."""
    full_V, full_F, kept = case.full_V, case.full_F, case.kept_vertex_ids
    n = case.V_holed.shape[0]
    order = -np.ones(full_V.shape[0], dtype=np.int64)
    order[kept] = np.arange(n)
    rest = np.nonzero(order < 0)[0]
    order[rest] = n + np.arange(rest.size)
    V_out = np.vstack([case.V_holed, full_V[rest]])
    # the GT patch's faces in full numbering: faces of full_F not in the holed mesh
    held = np.isin(_face_keys(full_F), _face_keys(kept[case.F_holed]))
    F_out = np.vstack([case.F_holed, order[full_F[~held]]])
    return V_out, F_out, n


def main(argv=None) -> int:
    import accuracy_cases as ac

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="see the module docstring for every metric")
    ap.add_argument("--mesh", default="kitten", help=f"one of {', '.join(ac.MESHES)} or scan:<mesh>")
    ap.add_argument("--radius", type=float, default=0.05)
    a = ap.parse_args(argv)
    for c in ac.make_cases([a.mesh], [a.radius], 1):
        V, F, n = perfect_fill(c)
        print(measure(c, V, F, n_old=n))
    return 0


if __name__ == "__main__":
    sys.exit(main())
