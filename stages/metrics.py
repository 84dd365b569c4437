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

from dde.metrics import (aspect_ratios, conformal_distortion, dihedral_angles, histogram, singular_values,
                         summarize, triangle_min_angles, willmore_energy)
from dde.topology import topology_summary
from .state import MeshState


# faces per Open3D call: get_self_intersecting_triangles compares every pair of the faces
# it is given, so a large fill is tested cell by cell (about this many faces each)
CELL_FACES = 4000


def _open3d_pairs(V: np.ndarray, F: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Open3D's intersecting pairs among the faces ``idx``, as ``(p, 2)`` face ids (the
    faces keep their shared vertices, so neighbours are not counted)."""
    import open3d as o3d

    used, inv = np.unique(F[idx].reshape(-1), return_inverse=True)
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V[used]),
                                  o3d.utility.Vector3iVector(inv.reshape(-1, 3).astype(np.int32)))
    return idx[np.asarray(m.get_self_intersecting_triangles(), dtype=np.int64).reshape(-1, 2)]


def _pairs_by_cells(V: np.ndarray, F: np.ndarray, idx: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                    cell_faces: int) -> np.ndarray:
    """:func:`_open3d_pairs` of the faces ``idx``, by cells of a uniform grid when they
    are more than ``cell_faces``: each face goes to every cell its bounding box meets (two
    triangles that cross have overlapping boxes, so they share a cell), Open3D tests each
    cell's faces, and a pair found in several cells is counted once.  The cell side is
    chosen so that a surface crossing a cell leaves about ``cell_faces / 2`` faces in it
    (from the mean face area).  Sorted unique ``(p, 2)`` pairs, smaller id first."""
    if idx.size <= cell_faces:
        pairs = _open3d_pairs(V, F, idx)
    else:
        from dde.geometry import cell_keys, face_areas, grid_cells

        origin = lo[idx].min(axis=0)
        span = float(np.max(hi[idx].max(axis=0) - origin))
        ext = (hi[idx] - lo[idx]).max(axis=1)  # cells no smaller than nearly every face's box
        h = max(float(np.sqrt(0.5 * cell_faces * face_areas(V, F[idx]).mean())), float(np.quantile(ext, 0.99)),
                span / 1e5, 1e-300)
        box, *cells = grid_cells(lo[idx], hi[idx], origin, h)
        key = cell_keys(*cells)
        order = np.argsort(key, kind="stable")
        cuts = np.flatnonzero(np.diff(key[order])) + 1
        found = [np.zeros((0, 2), dtype=np.int64)]
        for cell in np.split(idx[box[order]], cuts):  # one Open3D call per occupied cell
            if cell.size > 1:
                found.append(_open3d_pairs(V, F, cell))
        pairs = np.concatenate(found)
    pairs = np.sort(pairs, axis=1)
    return np.unique(pairs, axis=0) if pairs.size else pairs


def self_intersections(V: np.ndarray, F: np.ndarray, new_mask: np.ndarray, groups=None, *,
                       cell_faces: int = CELL_FACES) -> dict:
    """Intersecting triangle pairs that involve a new face (Open3D's exact test), each
    pair once.

    Each group of new faces (one filled hole; default: all of them) is tested against
    the faces whose bounding boxes overlap the group's, so a fill that pokes through a
    distant part of the mesh is found too.  Open3D compares every pair of the faces it is
    given, so a group with more than ``cell_faces`` faces around it is tested by cells
    (:func:`_pairs_by_cells`; the same pairs: 68k new faces of a 34k-vertex fill took
    34 s in one call).  Returns ``{"self_intersections": pairs,
    "self_intersecting_new_faces": count}``.
    """
    new_idx = np.nonzero(new_mask)[0]
    if new_idx.size == 0:
        return {"self_intersections": 0, "self_intersecting_new_faces": 0}
    from dde.geometry import TriangleIndex

    groups = [new_idx] if groups is None else groups
    index = TriangleIndex(V, F, expected_queries=len(groups))  # the faces near a fill, by box
    lo, hi = index.boxes()
    found = [np.zeros((0, 2), dtype=np.int64)]
    for g in groups:  # one iteration per filled hole
        near = np.zeros(F.shape[0], dtype=bool)
        near[index.faces_in_box(lo[g].min(0), hi[g].max(0))] = True
        near[g] = True
        glob = _pairs_by_cells(V, F, np.nonzero(near)[0], lo, hi, cell_faces)
        if glob.size:
            found.append(glob[np.isin(glob, g).any(axis=1)])
    pairs = np.unique(np.concatenate(found), axis=0)  # a pair of faces of two groups once
    hit = np.unique(pairs[new_mask[pairs]]) if pairs.size else pairs
    return {"self_intersections": int(pairs.shape[0]), "self_intersecting_new_faces": int(hit.size)}


def fill_distortions(state: MeshState) -> list[tuple[np.ndarray, int]]:
    """Per filled hole, σmax/σmin of the map from the parameterization the fill used
    (``fill.local_uv``) to its local system's faces, old faces along the hole first, and
    the number of those old faces: ``d[nold:]`` are the new faces."""
    out = []
    for chart, hid, fill in state.fills:  # one iteration per filled hole
        V = np.vstack([state.V[chart.vertices[fill.local_vertices]], fill.points])
        out.append((conformal_distortion(V, fill.local_uv, fill.local_faces),
                    fill.local_faces.shape[0] - fill.faces.shape[0]))
    return out


def run(state: MeshState, cfg) -> MeshState:
    dist_all, dist_new, dist_chart = [], [], []
    for chart in state.charts:  # LSCM quality of every chart, on the input geometry
        if chart.UV is not None:
            dist_chart.append(conformal_distortion(state.V[chart.vertices], chart.UV, chart.F))
    for d, nold in fill_distortions(state):
        dist_all.append(d)
        dist_new.append(d[nold:])
    cat = lambda xs: np.concatenate(xs) if xs else np.zeros(0)
    new_F = state.F[state.new_faces] if state.new_faces is not None else np.zeros((0, 3), np.int64)
    e0 = sum(f.optimizer.energy_initial for _, _, f in state.fills)
    e1 = sum(f.energy_final for _, _, f in state.fills)
    topo = topology_summary(state.F, state.V.shape[0]).as_dict()
    si = None
    moved = state.moved_faces if (state.moved_faces is not None
                                  and state.moved_faces.shape[0] == state.F.shape[0]) else None
    if (state.new_faces is not None or moved is not None) and (cfg is None or cfg.get("self_intersections", True)):
        # the new faces of each fill and each border extension (set by merge, extrapolate),
        # and the old faces that smoothing moved (set by smooth), each group against the mesh
        new = state.new_faces if state.new_faces is not None else np.zeros(state.F.shape[0], dtype=bool)
        groups = [g for g in state.new_face_groups if g.size] or ([np.flatnonzero(new)] if new.any() else [])
        if moved is not None and (moved & ~new).any():
            groups.append(np.flatnonzero(moved & ~new))
            new = new | moved
        si = self_intersections(state.V, state.F, new, groups or None)
    extra = quality_metrics(state, cfg)
    state.report["metrics"] = {
        "conformal_distortion": summarize(cat(dist_all)),
        "conformal_distortion_new_faces": summarize(cat(dist_new)),
        "conformal_distortion_charts_lscm": summarize(cat(dist_chart)),
        "mes_energy": {"before": e0, "after": e1,
                       "note": "sum over holes of the §2.3 energy of the edges that touch new vertices; "
                               "before = initial guess"},
        "new_triangle_min_angle_deg": summarize(triangle_min_angles(state.V, new_F)) if new_F.size else None,
        "holes_filled": int(sum(L.filled for L in state.loops)),
        "holes_to_fill": int(sum(L.kind == "hole" for L in state.loops)),
        "topology": topo,
        "self_intersections": si,
        **extra,
    }
    return state


def lscm_energy_normalized(V: np.ndarray, UV: np.ndarray, F: np.ndarray) -> float:
    """``Σ A (σ1 - σ2)² / Σ A 2 σ1 σ2`` over a chart (``A`` the uv area): the LSCM
    (conformal) energy relative to the area, 0 for a conformal map."""
    s = singular_values(V, UV, F)
    q = UV[F]
    A = 0.5 * np.abs((q[:, 1, 0] - q[:, 0, 0]) * (q[:, 2, 1] - q[:, 0, 1]) - (q[:, 1, 1] - q[:, 0, 1]) * (q[:, 2, 0] - q[:, 0, 0]))
    den = float(np.sum(A * 2.0 * s[:, 0] * s[:, 1]))
    return float(np.sum(A * (s[:, 0] - s[:, 1]) ** 2) / den) if den > 0 else 0.0


def distances_to_input(V0: np.ndarray, F0: np.ndarray, V1: np.ndarray, F1: np.ndarray) -> dict:
    """Hausdorff and RMS distances between the cleaned input and the output (Open3D's
    RaycastingScene: the vertices of each against the other surface), model units.
    Vertices shared by both (same index and position, used by both) count as 0 and are
    not cast.  The scene is float32: coordinates are taken relative to the input's
    bounding-box centre first (at map coordinates, 4e6 m, float32 steps are 0.25 m, and
    every distance of a scan 25 cm across came out 0)."""
    import open3d as o3d

    c = 0.5 * (V0.min(axis=0) + V0.max(axis=0)) if V0.size else np.zeros(3)

    def dist(P, V, F, same):
        """Distances of the points ``P`` to the surface ``(V, F)``; 0 where ``same`` (the
        point is a vertex of that surface), so only the other points are cast."""
        d = np.zeros(P.shape[0])
        q = np.nonzero(~same)[0]
        if q.size:
            sc = o3d.t.geometry.RaycastingScene()
            sc.add_triangles(o3d.core.Tensor((V - c).astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))
            d[q] = sc.compute_distance(o3d.core.Tensor((P[q] - c).astype(np.float32))).numpy()
        return d

    # a vertex at the same index and position in both meshes, used by faces of both,
    # lies on both surfaces: its distance is 0 (the fills append vertices, old ones stay)
    n = min(V0.shape[0], V1.shape[0])
    used0 = np.zeros(V0.shape[0], dtype=bool)
    used0[F0.reshape(-1)] = True
    used1 = np.zeros(V1.shape[0], dtype=bool)
    used1[F1.reshape(-1)] = True
    both = np.all(V0[:n] == V1[:n], axis=1) & used0[:n] & used1[:n]
    a = dist(V1, V0, F0, np.r_[both, np.zeros(V1.shape[0] - n, dtype=bool)])  # output -> input
    b = dist(V0, V1, F1, np.r_[both, np.zeros(V0.shape[0] - n, dtype=bool)])  # input -> output
    d = np.concatenate([a, b])
    return {"hausdorff": float(d.max()), "rms": float(np.sqrt(np.mean(d ** 2))),
            "output_to_input_max": float(a.max()), "input_to_output_max": float(b.max())}


def willmore_after(state: MeshState, before: float | None, known: tuple | None = None) -> float:
    """∫H² of the output (:func:`dde.metrics.willmore_energy`).  When the output is the
    cleaned input with faces and vertices appended (old vertices and faces unchanged and
    first: fills and offset bands, no crop, blend or smoothing), only the terms of the
    vertices of the appended faces change (a term depends on the vertex's star alone), so
    it is ``before`` less their old terms plus their new ones: two local sums instead of a
    second cotangent Laplacian of the whole mesh (2.5 s at 1M vertices); the same value up
    to the order of the sum.  ``known``: ``(vertices, their ∫H² in the output)`` when the
    caller has it (the report's ``new_region``), used when they are those vertices."""
    V, F = state.V, state.F
    V0, F0 = state.clean_V, state.clean_F
    if (before is None or V.shape[0] < V0.shape[0] or F.shape[0] < F0.shape[0]
            or not np.array_equal(F[:F0.shape[0]], F0) or not np.array_equal(V[:V0.shape[0]], V0)):
        return willmore_energy(V, F)
    touched = np.unique(F[F0.shape[0]:])
    if touched.size == 0:
        return before
    old = touched[touched < V0.shape[0]]
    now = known[1] if known is not None and np.array_equal(known[0], touched) else willmore_energy(V, F, touched)
    return before - (willmore_energy(V0, F0, old) if old.size else 0.0) + now


def quality_metrics(state: MeshState, cfg) -> dict:
    """The report's comparable metrics: curvature energy (∫H², parameterization-free),
    aspect ratios of the new faces, G1 continuity at the fills' rims, distances to the
    input, per-chart distortion and normalized LSCM energy."""
    out: dict = {}
    V, F = state.V, state.F
    new = state.new_faces if state.new_faces is not None else np.zeros(F.shape[0], dtype=bool)
    newv = np.unique(F[new]) if new.any() else np.zeros(0, dtype=np.int64)
    e_before = willmore_energy(state.clean_V, state.clean_F) if state.clean_V is not None else None
    e_new = willmore_energy(V, F, newv) if newv.size else 0.0
    out["curvature_energy"] = {
        "note": "integral of H^2 (mean curvature), cotangent Laplacian, boundary vertices excluded",
        "before": e_before, "after": willmore_after(state, e_before, (newv, e_new)), "new_region": e_new}
    if new.any():
        out["new_triangle_aspect_ratio"] = {**summarize(aspect_ratios(V, F[new])),
                                            "histogram": histogram(aspect_ratios(V, F[new]))}
    rims = [state.loops[h].vertices for _, h, _ in state.fills]
    if rims:
        E = np.concatenate([np.c_[r, np.roll(r, -1)] for r in rims])
        rim_d = dihedral_angles(V, F, E)
        old_F = F[~new]
        inner = dihedral_angles(V, old_F) if old_F.shape[0] else np.zeros(0)
        rm, im = float(np.nanmean(rim_d)), float(np.mean(inner)) if inner.size else float("nan")
        out["g1_at_fill_rims"] = {"rim_dihedral_mean_deg": rm, "rim_dihedral_max_deg": float(np.nanmax(rim_d)),
                                  "interior_dihedral_mean_deg": im, "ratio": rm / im if im > 0 else None}
    if (cfg is None or cfg.get("distance_to_input", True)) and state.clean_V is not None:
        d = distances_to_input(state.clean_V, state.clean_F, V, F)
        diag = max(state.diag, 1e-300)
        out["distance_to_input"] = {**d, "hausdorff_rel_diag": d["hausdorff"] / diag, "rms_rel_diag": d["rms"] / diag}
    per = []
    for chart in state.charts:  # per-chart LSCM quality on the input geometry
        if chart.UV is not None:
            Vc = V[chart.vertices]
            if state.clean_V is not None:  # the input geometry where the vertex is an input one (not blended)
                inp = chart.vertices < state.clean_V.shape[0]
                Vc[inp] = state.clean_V[chart.vertices[inp]]
            d = conformal_distortion(Vc, chart.UV, chart.F)
            per.append({"id": chart.id, "strategy": chart.strategy, **{k: v for k, v in summarize(d).items()},
                        "lscm_energy_normalized": lscm_energy_normalized(Vc, chart.UV, chart.F)})
    out["charts"] = per
    return out
