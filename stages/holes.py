"""Stage *holes*: find the boundary loops and decide which to fill.

Loops are traced by :func:`dde.topology.boundary_loops`, which is robust to pinched
vertices.  Each loop is a *hole* (to fill) or a *border* (left open), by this
policy, applied in order:

1. ``fill_all: true`` makes every loop a hole;
2. a loop with more than ``max_hole_edges`` edges (a count) is a border;
3. a loop longer than ``max_hole_perimeter_rel_diag`` (relative to the bounding-box
   diagonal) is a border;
4. ``tube_end_max_alignment`` and ``tube_end_max_coherence``: a loop is a border when the
   faces within two rings of it are nearly parallel to the loop's least-squares plane
   normal and their normals point all around it, the open end of a tube
   (:func:`loop_alignment`: the area-weighted mean ``|n_face · n_loop|`` is below the
   first threshold, and the length of the mean face normal below the second; at the ends
   of ``drill_vrip.ply`` 0.26 / 0.15 and 0.07 / 0.03, around the holes of the scans in
   ``../shared/data`` alignments of 0.8-1; a hole in a rough or creased region, such as
   a 227-edge occlusion hole of pymeshlab's ``rangemaps/face000.ply`` (0.28 / 0.72) or
   the small holes of a ball-pivoting mesh (0.33-0.39 / 0.4-0.8), is steep to its loop's
   plane and still faces one way): DDE would continue a tube instead of closing it;
5. ``longest_loop_is_border``: the longest loop of each open component is its border
   when ``true``; never when ``false``; with ``auto`` only when it is long compared with
   the component's area: ``L² / (4π A) >= border_isoperimetric_min`` (1 for a flat disc
   bounded by the loop, about 0.5 for a hemisphere, and below 0.02 for the holes of a
   closed scan such as the Stanford bunny).

Loops listed by id in ``extrapolate.borders`` (when ``extrapolate.mode`` is not
``none``) are borders in any case: the user asked for them to be extended.
"""
from __future__ import annotations

import numpy as np

from dde.topology import boundary_loops, face_components, ring_faces, twins, unique_edges
from .state import Loop, MeshState


def loop_alignment(V: np.ndarray, F: np.ndarray, loop: np.ndarray, rings: int = 2, VF=None) -> tuple[float, float]:
    """``(alignment, coherence)`` of the faces within ``rings`` of a loop: the area-weighted
    mean ``|n_face · n_loop|`` (``n_loop`` the normal of the loop's least-squares plane),
    near 1 for a hole in a surface and near 0 at the open end of a tube; and
    ``|Σ a_f n_f| / Σ a_f``, the length of the area-weighted mean of the unit face normals,
    near 0 at a tube end too (the walls' normals point outward all around the loop, and
    cancel) but not in a rough or creased region around a small hole, where the faces
    are steep to a least-squares plane of a few outline points yet face one way."""
    P = V[loop]
    _, _, Wt = np.linalg.svd(P - P.mean(axis=0), full_matrices=False)
    q = V[F[ring_faces(F, V.shape[0], loop, rings, VF)]]
    fn = np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0])
    a = np.linalg.norm(fn, axis=1)
    if a.sum() <= 0:
        return 1.0, 1.0
    return float(np.sum(np.abs(fn @ Wt[2])) / a.sum()), float(np.linalg.norm(fn.sum(axis=0)) / a.sum())


def classify(state: MeshState, cfg) -> list[Loop]:
    V, F = state.V, state.F
    n = V.shape[0]
    edges = unique_edges(F)  # one grouping of the half-edges for the loops and the components
    raw = boundary_loops(F, n, twins(F, n, edges))
    ncomp, lab = face_components(F, n, edges)
    state.face_component = lab  # the charts stage uses the same labels
    q = V[F]
    area = 0.5 * np.linalg.norm(np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]), axis=1)
    comp_area = np.bincount(lab, weights=area, minlength=ncomp)
    diag = state.diag
    loops: list[Loop] = []
    for i, bl in enumerate(raw):  # one iteration per loop
        v = bl.vertices
        per = float(np.linalg.norm(V[v] - V[np.roll(v, -1)], axis=1).sum())
        loops.append(Loop(id=i, vertices=v, halfedges=bl.halfedges, component=int(lab[bl.halfedges[0] // 3]), perimeter=per))
    if cfg.fill_all:
        return loops
    tube = float(cfg.get("tube_end_max_alignment", 0.0) or 0.0)
    coherent = cfg.get("tube_end_max_coherence")
    coherent = 1.0 if coherent is None else float(coherent)  # 1: the alignment alone decides
    VF = state.vertex_faces() if tube > 0 else None  # built once, not once per loop
    for L in loops:
        if cfg.max_hole_edges is not None and L.edges > cfg.max_hole_edges:
            L.kind, L.reason = "border", f"more than max_hole_edges={cfg.max_hole_edges} edges"
        elif cfg.max_hole_perimeter_rel_diag is not None and L.perimeter > cfg.max_hole_perimeter_rel_diag * diag:
            L.kind, L.reason = "border", (f"perimeter {L.perimeter / diag:.3g} × diagonal exceeds "
                                          f"max_hole_perimeter_rel_diag={cfg.max_hole_perimeter_rel_diag}")
        elif tube > 0 and (m := loop_alignment(V, F, L.vertices, VF=VF))[0] < tube and m[1] < coherent:
            L.kind, L.reason = "border", (f"open end of a tube: alignment {m[0]:.2f} of the surrounding "
                                          f"faces with the loop's normal < tube_end_max_alignment={tube}, "
                                          f"coherence of their normals {m[1]:.2f} < tube_end_max_coherence={coherent}")
    mode = str(cfg.longest_loop_is_border).lower()
    if mode in ("true", "auto"):
        by_comp: dict = {}
        for L in loops:
            if L.component not in by_comp or L.perimeter > by_comp[L.component].perimeter:
                by_comp[L.component] = L
        for c, L in by_comp.items():
            ratio = L.perimeter**2 / (4.0 * np.pi * max(comp_area[c], 1e-300))
            if mode == "true":
                L.kind, L.reason = "border", "longest loop of its component"
            elif ratio >= cfg.border_isoperimetric_min and L.kind == "hole":
                L.kind, L.reason = "border", (f"longest loop of its component, L²/(4πA) = {ratio:.3g} "
                                              f">= border_isoperimetric_min={cfg.border_isoperimetric_min}")
    return loops


def run(state: MeshState, cfg, borders=None) -> MeshState:
    """Classify the loops; ``borders`` (loop ids, from ``extrapolate.borders`` when it
    lists ids) are made borders whatever the policy says, so they can be extended."""
    state.loops = classify(state, cfg)
    for i in borders or []:
        if 0 <= int(i) < len(state.loops) and state.loops[int(i)].kind != "border":
            state.loops[int(i)].kind = "border"
            state.loops[int(i)].reason = "selected by extrapolate.borders"
    diag = state.diag
    state.report["loops"] = [
        {"id": L.id, "edges": L.edges, "perimeter": L.perimeter, "perimeter_rel_diag": L.perimeter / diag,
         "component": L.component, "kind": L.kind, "reason": L.reason}
        for L in state.loops]
    return state
