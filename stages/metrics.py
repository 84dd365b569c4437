"""Stage *metrics*: quality of the repair, recorded in the report.

* conformal distortion σ_max/σ_min of the map from parameter space to the output
  surface, over each filled region (the new faces and the old faces along the hole)
  and over the new faces only; and of every chart's LSCM map on the input;
* the §2.3 MES energy of the optimized region of every hole, before (the harmonic
  initial guess) and after the minimization, summed over holes;
* the minimum angle of the new triangles, in degrees;
* the topology of the output (components, boundary loops, genus, manifoldness);
* self-intersections that involve a new face (Open3D's exact triangle test on the faces
  near each fill), so that a fill that folds through the scan is never silent.
"""
from __future__ import annotations

import numpy as np

from dde.metrics import conformal_distortion, summarize, triangle_min_angles
from dde.topology import topology_summary
from .state import MeshState


def self_intersections(V: np.ndarray, F: np.ndarray, new_mask: np.ndarray, groups=None) -> dict:
    """Intersecting triangle pairs that involve a new face (Open3D's exact test).

    Each group of new faces (one filled hole; default: all of them) is tested against
    the faces whose bounding boxes overlap the group's, so a fill that pokes through a
    distant part of the mesh is found too.  Returns ``{"self_intersections": pairs,
    "self_intersecting_new_faces": count}``.
    """
    import open3d as o3d

    new_idx = np.nonzero(new_mask)[0]
    if new_idx.size == 0:
        return {"self_intersections": 0, "self_intersecting_new_faces": 0}
    from scipy.spatial import cKDTree

    q = V[F]
    lo, hi = q.min(1), q.max(1)
    centre = 0.5 * (lo + hi)
    reach = float(np.max(np.linalg.norm(hi - lo, axis=1))) * 0.5  # largest face half-diagonal
    tree = cKDTree(centre)  # faces near a fill, without a pass over every face per fill
    groups = [new_idx] if groups is None else groups
    pairs_all, hit_faces = 0, set()
    for g in groups:  # one iteration per filled hole
        blo, bhi = lo[g].min(0), hi[g].max(0)
        cand = np.asarray(tree.query_ball_point(0.5 * (blo + bhi), 0.5 * np.linalg.norm(bhi - blo) + reach),
                          dtype=np.int64)
        near = np.zeros(F.shape[0], dtype=bool)
        near[cand[np.all(hi[cand] >= blo, axis=1) & np.all(lo[cand] <= bhi, axis=1)]] = True
        near[g] = True
        idx = np.nonzero(near)[0]
        used, inv = np.unique(F[idx].reshape(-1), return_inverse=True)
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V[used]),
                                      o3d.utility.Vector3iVector(inv.reshape(-1, 3).astype(np.int32)))
        pairs = np.asarray(m.get_self_intersecting_triangles()).reshape(-1, 2)
        if pairs.size == 0:
            continue
        glob = idx[pairs]
        mine = np.isin(glob, g)
        keep = mine.any(axis=1)
        pairs_all += int(keep.sum())
        hit_faces.update(np.unique(glob[mine]).tolist())
    return {"self_intersections": pairs_all, "self_intersecting_new_faces": len(hit_faces)}


def run(state: MeshState, cfg) -> MeshState:
    dist_all, dist_new, dist_chart = [], [], []
    for chart in state.charts:  # LSCM quality of every chart, on the input geometry
        if chart.UV is not None:
            dist_chart.append(conformal_distortion(state.V[chart.vertices], chart.UV, chart.F))
    for chart, hid, fill in state.fills:  # one iteration per filled hole
        V = np.vstack([state.V[chart.vertices[fill.local_vertices]], fill.points])
        d = conformal_distortion(V, fill.local_uv, fill.local_faces)
        nold = fill.local_faces.shape[0] - fill.faces.shape[0]
        dist_all.append(d)
        dist_new.append(d[nold:])
    cat = lambda xs: np.concatenate(xs) if xs else np.zeros(0)
    new_F = state.F[state.new_faces] if state.new_faces is not None else np.zeros((0, 3), np.int64)
    e0 = sum(f.optimizer.energy_initial for _, _, f in state.fills)
    e1 = sum(f.energy_final for _, _, f in state.fills)
    topo = topology_summary(state.F, state.V.shape[0]).as_dict()
    si = None
    if state.new_faces is not None and (cfg is None or cfg.get("self_intersections", True)):
        # the new faces of each fill and each border extension (set by merge, extrapolate)
        groups = [g for g in state.new_face_groups if g.size] or None
        si = self_intersections(state.V, state.F, state.new_faces, groups)
    state.report["metrics"] = {
        "conformal_distortion": summarize(cat(dist_all)),
        "conformal_distortion_new_faces": summarize(cat(dist_new)),
        "conformal_distortion_charts_lscm": summarize(cat(dist_chart)),
        "mes_energy": {"before": e0, "after": e1,
                       "note": "sum over holes of the §2.3 energy of the edges that touch new vertices; "
                               "before = harmonic initial guess"},
        "new_triangle_min_angle_deg": summarize(triangle_min_angles(state.V, new_F)) if new_F.size else None,
        "holes_filled": int(sum(L.filled for L in state.loops)),
        "holes_to_fill": int(sum(L.kind == "hole" for L in state.loops)),
        "topology": topo,
        "self_intersections": si,
    }
    return state
