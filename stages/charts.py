"""Stage *charts*: cut the mesh into charts that DDE can parameterize.

A chart is a connected, genus-0 set of faces (a topological disc, possibly with
holes) whose boundary holds the holes it fills.  Strategies (``charts.strategy``):

* ``global``: a whole component that is a disc with holes, as in the paper;
* ``per_hole``: the faces within ``ring_width_edges`` face rings (a count of edges)
  around each hole, shrunk (down to ``min_ring_width_edges``) or grown (up to
  ``max_ring_width_edges``) until the chart is a disc with holes; holes whose rings
  overlap share one chart;
* ``auto``: ``per_hole``, except for components that are discs with holes (genus 0 with
  at least one border loop, which bounds the chart) of at most ``global_max_faces`` faces,
  which get ``global``.  The default ``global_max_faces`` is 0, so every hole gets its
  per-hole chart (3 rings by default): on the cut holes of ``bench_accuracy.py`` (96 cases,
  ``scripts/bench_chart_choice.py``, ``benchmarks/charts_accuracy.md``) the global chart
  was no closer to the ground truth than rings of 3, 5 or 8 faces around the hole, its new
  faces were the least conformal to the parameterization, and its LSCM costs a solve over
  the whole component for each run (2-4x the time of the fill on the open scans) and
  shrinks far regions by factors up to 1e5-1e7 in area (measured on
  demosthenes_bust.obj); of the rings, 3 gave the most conformal fills and the fastest.  A
  hole that fails in its global chart is retried in a per-hole chart when
  ``retry_per_hole`` is true.

Pinched vertices inside a chart are split, one copy per fan, so that the chart is a
manifold disc; the copies are merged back by the *merge* stage.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from dde.topology import LocalChart, edge_connected_part, face_components, local_chart, ring_face_ids
from .state import Chart, MeshState

STRATEGIES = ("auto", "global", "per_hole")


def extract_chart(state: MeshState, faces: np.ndarray, hole_ids: list[int], lc: LocalChart | None = None):
    """Local arrays of the chart made of the faces ``faces`` (sorted unique ids; a ring of
    a large mesh is indexed by its faces, not by a mask over all of them); ``None`` unless
    it is a connected genus-0 disc with holes whose boundary contains every listed hole.  ``lc``: the
    :func:`~dde.topology.local_chart` of those faces when the caller already has it.

    Returns ``(faces, vertices, F_local, hole_loops, loops)`` or ``(None, reason)``;
    ``loops``: every :class:`~dde.topology.BoundaryLoop` of the chart (local ids, longest
    first), which LSCM's pin choice reads instead of tracing them again.
    """
    lc = local_chart(state.F, faces) if lc is None else lc
    F2, vertices, loops, chi = lc.F, lc.vertices, lc.loops, lc.euler
    if lc.components != 1:
        return None, f"chart has {lc.components} components"
    if chi != 2 - len(loops):
        return None, f"chart is not a disc with holes (genus {(2 - len(loops) - chi) / 2:g})"
    # local half-edge of each hole: global face -> local face
    he_to_loop = np.full(3 * F2.shape[0], -1, dtype=np.int64)
    for li, L in enumerate(loops):  # one iteration per loop
        he_to_loop[L.halfedges] = li
    hole_loops = []
    for hid in hole_ids:
        h = int(state.loops[hid].halfedges[0])
        p = int(np.searchsorted(faces, h // 3))  # faces is sorted
        lf = p if p < faces.size and faces[p] == h // 3 else -1
        li = he_to_loop[3 * lf + h % 3] if lf >= 0 else -1
        if li < 0:
            return None, f"hole {hid} is not on the chart's boundary"
        hole_loops.append(loops[li].vertices)
    return (faces, vertices, F2, hole_loops, loops), ""


def global_charts(state: MeshState, comp: int, hole_ids: list[int], next_id: int, lc: LocalChart | None = None):
    """One chart for the whole component.  When every loop of the component is a hole,
    the longest one must stay the chart's outer boundary and is reported as failed.
    ``lc``: the component's :func:`~dde.topology.local_chart`, when already built."""
    failures: dict = {}
    comp_loops = [L for L in state.loops if L.component == comp]
    if all(L.kind == "hole" for L in comp_loops):
        outer = max(comp_loops, key=lambda L: (L.perimeter, -L.id)).id
        failures[outer] = "outer boundary of the global chart (use charts=auto or charts=per_hole)"
        hole_ids = [h for h in hole_ids if h != outer]
    got, reason = extract_chart(state, np.flatnonzero(state.face_component == comp), hole_ids, lc)
    if got is None:  # charts=global on a component that is no disc with holes: say what works
        reason += " (charts=global needs a disc with holes: use charts=auto or charts=per_hole)"
        return [], {**failures, **{h: reason for h in hole_ids}}
    faces, vertices, Fl, hl, loops = got
    return [Chart(id=next_id, strategy="global", faces=faces, vertices=vertices, F=Fl,
                  holes=list(hole_ids), hole_loops=hl, loops=loops)], failures


def hole_ring(state: MeshState, hole_id: int, width: int, VF=None) -> np.ndarray:
    """The sorted face ids of a hole's ring: the faces within ``width`` face rings of its
    vertices (a count of edges, :func:`~dde.topology.ring_face_ids`) that are
    edge-connected, through the ring, to the hole's own faces
    (:func:`~dde.topology.edge_connected_part`).  The faces that touch the ring only at a
    pinched vertex (another sheet of a raw reconstruction) are left out, so they do not
    make the ring several pieces or close a handle through that vertex."""
    L = state.loops[hole_id]
    ids = ring_face_ids(state.F, state.V.shape[0], L.vertices, width,
                        state.vertex_faces() if VF is None else VF)
    ids = ids[state.face_component[ids] == L.component]
    return edge_connected_part(state.F, ids, np.unique(L.halfedges // 3))


def per_hole_charts(state: MeshState, hole_ids: list[int], widths: list[int], next_id: int):
    """Per-hole charts for the given holes, trying the ring widths in order.

    Returns ``(charts, failures)`` with ``failures`` mapping hole id to a reason; the
    loops of the failures are marked ``unchartable`` (those of the charts are not).
    """
    VF = state.vertex_faces()
    todo = list(hole_ids)
    charts: list[Chart] = []
    reasons: dict = {}
    grouped: set = set()  # holes that failed in a chart shared with other holes

    def take(got, members, w):  # a chart of extract_chart for these holes, at ring width w
        faces, vertices, Fl, hl, loops = got
        charts.append(Chart(id=next_id + len(charts), strategy="per_hole", faces=faces, vertices=vertices,
                            F=Fl, holes=list(members), hole_loops=hl, ring_width=w, loops=loops))
        for h in members:
            reasons.pop(h, None)
            state.loops[h].unchartable = False

    for w in widths:  # a handful of widths
        if not todo:
            break
        # each hole's ring as face ids: a dense (holes x faces) float matrix would take
        # 8 bytes x holes x faces (1.6 GB for 100 holes in a 1M-vertex scan)
        rings = [hole_ring(state, h, w, VF) for h in todo]  # one per hole
        rows = np.repeat(np.arange(len(todo)), [r.size for r in rings])
        cols = np.concatenate(rings)
        M = sp.csr_matrix((np.ones(cols.size), (rows, cols)), shape=(len(todo), state.F.shape[0]))
        overlap = (M @ M.T).tocsr()
        ng, glab = connected_components(overlap, directed=False)
        nxt = []
        for g in range(ng):  # one iteration per group of holes
            members = [todo[i] for i in np.nonzero(glab == g)[0]]
            got, reason = extract_chart(state, np.unique(np.concatenate([rings[i] for i in np.nonzero(glab == g)[0]])),
                                        members)
            if got is None:
                nxt += members
                for h in members:
                    reasons[h] = f"ring width {w}: {reason}"
                    if len(members) > 1:
                        grouped.add(h)
                continue
            take(got, members, w)
        todo = nxt
    # a hole left after failing in a group: its own ring alone, which may be a disc where
    # the union with its neighbours' rings closes a handle (the charts of a group's
    # members then overlap, as those of the dde stage's retries do: a fill adds faces
    # inside its own hole only, and later fills are checked against earlier ones)
    alone = [h for h in todo if h in grouped]
    for w in widths if alone else []:  # a handful of widths
        nxt = []
        for h in alone:  # one iteration per hole left
            got, _ = extract_chart(state, hole_ring(state, h, w, VF), [h])
            if got is None:
                nxt.append(h)
            else:
                take(got, [h], w)
        alone = nxt
    todo = [h for h in todo if h not in grouped or h in alone]
    for h in todo:  # the last resorts alone may close them (stages.dde, rim_chart)
        state.loops[h].unchartable = True
    return charts, {h: reasons.get(h, "no valid chart") for h in todo}


def rim_chart(state: MeshState, hole_id: int, chart_id: int) -> Chart:
    """The faces around a hole's vertices (one ring), as they are: not tested for being a
    disc, no pinched vertex split (``strategy="rim"``).  For the holes that no chart
    holds, which only the last resorts close (:func:`dde.fill.close_without_chart`):
    they need the faces along the outline (the normals of its min-dihedral patch) and
    those that share its vertices (the crossing test by index, not by coordinates)."""
    L = state.loops[hole_id]
    faces = ring_face_ids(state.F, state.V.shape[0], L.vertices, 1, state.vertex_faces())
    vertices, Fl = np.unique(state.F[faces], return_inverse=True)
    return Chart(id=chart_id, strategy="rim", faces=faces, vertices=vertices, F=Fl.reshape(-1, 3),
                 holes=[hole_id], hole_loops=[np.searchsorted(vertices, L.vertices)], ring_width=1)


def ring_widths(cfg, below: int | None = None) -> list[int]:
    """The widths to try: the configured one, then smaller, then larger."""
    w0 = int(cfg.ring_width_edges) if below is None else int(below) - 1
    lo, hi = int(cfg.min_ring_width_edges), int(cfg.max_ring_width_edges)
    down = list(range(min(w0, hi), lo - 1, -1))
    up = list(range(max(w0, lo) + 1, hi + 1)) if below is None else []
    return [w for w in down + up if w >= 1]


def component_chart(state: MeshState, comp: int) -> LocalChart | None:
    """The component's :func:`~dde.topology.local_chart` when it is genus 0 with at least
    one border (a loop left open, which bounds the chart), else None: a component whose
    every loop is a hole is treated as closed."""
    if not any(L.component == comp and L.kind == "border" for L in state.loops):
        return None
    faces = np.flatnonzero(state.face_component == comp)
    lc = local_chart(state.F, faces)
    got, _ = extract_chart(state, faces, [], lc)
    return lc if got is not None else None


def component_is_disc_with_holes(state: MeshState, comp: int) -> bool:
    """:func:`component_chart` as a yes/no."""
    return component_chart(state, comp) is not None


def run(state: MeshState, cfg) -> MeshState:
    strategy = str(cfg.strategy)
    if strategy not in STRATEGIES:
        from dde.errors import ConfigError
        raise ConfigError(f"charts.strategy must be one of {STRATEGIES}, got {strategy!r}")
    if state.face_component is None or state.face_component.shape[0] != state.F.shape[0]:
        _, state.face_component = face_components(state.F, state.V.shape[0])
    holes_by_comp: dict = {}
    for L in state.loops:
        if L.kind == "hole":
            holes_by_comp.setdefault(L.component, []).append(L.id)
    charts: list[Chart] = []
    failures: dict = {}
    for comp, hids in sorted(holes_by_comp.items()):  # one iteration per component
        small = int(np.sum(state.face_component == comp)) <= int(cfg.get("global_max_faces", 0) or 0)
        lc = component_chart(state, comp) if strategy == "auto" and small else None
        use_global = strategy == "global" or lc is not None
        if use_global:  # the component's local chart is built once, for the test and the chart
            c, f = global_charts(state, comp, hids, len(charts), lc)
            if f and strategy == "auto" and cfg.retry_per_hole:
                c2, f = per_hole_charts(state, list(f), ring_widths(cfg), len(charts) + len(c))
                c += c2
        else:
            c, f = per_hole_charts(state, hids, ring_widths(cfg), len(charts))
        charts += c
        failures.update(f)
    for h, reason in failures.items():
        state.loops[h].reason = f"no chart: {reason}"
    state.charts = charts
    if cfg.get("report_atlas", False):  # the automatic atlas of the whole mesh, for the report
        from dde.atlas import atlas_report, build_atlas
        at = build_atlas(state.V, state.F, target_chart_faces=int(cfg.get("atlas_chart_faces", 20000)),
                         max_conformal_distortion=float(cfg.get("max_conformal_distortion", 4.0)))
        state.report["atlas"] = {**atlas_report(at, state.diag),
                                 "per_chart": [{"faces": int(c.faces.size), "method": c.method,
                                                "distortion_p95": c.distortion_p95,
                                                "distortion_max": c.distortion_max, "reason": c.reason}
                                               for c in at.charts]}
    state.report["charts"] = [
        {"id": c.id, "strategy": c.strategy, "faces": int(c.faces.size), "vertices": int(c.vertices.size),
         "holes": list(c.holes), "ring_width_edges": c.ring_width} for c in charts]
    return state
