"""Stage *dde*: fill every chart's holes with Dual Domain Extrapolation.

Per chart: LSCM (§2.1), constrained Delaunay triangulation of each hole in parameter
space refined to the local average triangle area (steps 3-4), then minimization of
the §2.3 MES energy over the new vertices (step 5); see :mod:`dde.fill`.

A hole that fails in its chart (LSCM flips, an outline that overlaps the chart in
parameter space, ...) is retried in a smaller per-hole chart when
``charts.retry_per_hole`` is true.  Only then, for the holes left, the per-hole chart is
tried once more with the fallback parameterizations of :mod:`dde.fill` (a planar
projection of the hole's ring, then Tutte's embedding), which are less conformal than
LSCM.  A hole that no chart holds (every ring of faces around it closes a handle or
meets non-manifold edges, as in decimated scans) gets the last resorts alone, in the
faces around it (:func:`stages.charts.rim_chart`, :func:`dde.fill.close_without_chart`):
the min-dihedral patch of its outline, else a fan, with no new surface crossed.  A hole
that fails everywhere is reported with its reason and left open, and the other holes
are still filled.
"""
from __future__ import annotations

import dataclasses
import time
from collections import deque

import numpy as np

from dde.errors import ConfigError, DDEError
from dde.fill import (INITIAL_GUESSES, LAST_RESORTS, FillOptions, HoleFill, close_without_chart, edge_keys,
                      fill_holes_in_chart, merge_edge_keys, new_chord_keys)
from dde.geometry import PlacedTriangles, TriangleIndex, crossing_pairs
from dde.topology import face_components, ring_face_ids
from dde.triangulate import OUTLINE_AREA
from dde.optimize import Convergence
from .charts import per_hole_charts, rim_chart, ring_widths
from .state import MeshState


def max_memory_gb(o) -> float | None:
    """``optimize.max_memory_gb``, the limit of the memory estimate of every sparse
    factorization in GB: a number, ``null`` (no limit) or ``auto`` (80% of this machine's
    physical memory)."""
    v = o.get("max_memory_gb", "auto")
    if v is None or str(v).lower() in ("none", "null"):
        return None
    if str(v).lower() == "auto":
        import os
        try:
            return round(0.8 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 1e9, 2)
        except (ValueError, OSError, AttributeError):  # no sysconf: no limit
            return None
    try:
        gb = float(v)
    except ValueError:
        raise ConfigError(f"optimize.max_memory_gb must be a number of GB, auto or null, got {v!r}") from None
    if not gb > 0:
        raise ConfigError(f"optimize.max_memory_gb must be positive, got {v!r}")
    return gb


def optimizer_options(o) -> dict:
    """The :class:`dde.optimize.OptimizerSettings` fields of every operator's options
    (fill, extrapolate, smooth, blend), from the ``optimize`` group: method, weighting,
    SQP first norms and warm start, dof, backend, solver reuse, BFGS preconditioner, the
    memory guard and the shared convergence test."""
    return dict(method=str(o.method), weighting=str(o.weighting), dof=str(o.dof), backend=str(o.backend),
                sqp_first_norms=str(o.get("sqp_first_norms", "current")),
                warm_start_sqp_iterations=int(o.get("warm_start_sqp_iterations", 0)),
                reuse_factorization=bool(o.get("reuse_factorization", True)),
                bfgs_preconditioner=str(o.get("bfgs_preconditioner", "sqp")), max_memory_gb=max_memory_gb(o),
                convergence=Convergence(rel_decrease=float(o.rel_decrease), rel_gradient=float(o.rel_gradient),
                                        max_iterations=int(o.max_iterations)))


def with_deadline(opts, t0: float, budget):
    """``opts`` whose minimizations stop ``budget`` seconds after ``t0`` (a stage's time
    budget: ``Convergence.deadline``), and that deadline; unchanged and ``None`` when
    ``budget`` is ``None``."""
    if budget is None:
        return opts, None
    import dataclasses
    deadline = t0 + float(budget)
    return dataclasses.replace(opts, convergence=dataclasses.replace(opts.convergence, deadline=deadline)), deadline


def fill_options(cfg) -> FillOptions:
    f, o = cfg.fill, cfg.optimize
    if str(f.get("last_resort", "dihedral_patch")) not in LAST_RESORTS:
        raise ConfigError(f"fill.last_resort must be one of {LAST_RESORTS}, got {f.get('last_resort')!r}")
    if str(f.get("outline_area", "empty")) not in OUTLINE_AREA:
        raise ConfigError(f"fill.outline_area must be one of {OUTLINE_AREA}, got {f.get('outline_area')!r}")
    if str(f.get("initial_guess", "biharmonic")) not in INITIAL_GUESSES:
        raise ConfigError(f"fill.initial_guess must be one of {INITIAL_GUESSES}, got {f.get('initial_guess')!r}")
    return FillOptions(
        area_reference=str(f.area_reference), local_rings=int(f.local_rings),
        area_scale=float(f.area_scale), min_angle_deg=float(f.min_angle_deg),
        outline_area=str(f.get("outline_area", "empty")),
        max_new_vertices=int(f.max_new_vertices), projection_fallback=bool(f.projection_fallback),
        min_new_angle_deg=float(f.min_new_angle_deg), skinny_max_rounds=int(f.skinny_max_rounds),
        max_fold_deg=None if f.get("max_fold_deg", 120.0) is None else float(f.get("max_fold_deg", 120.0)),
        skinny_score=str(f.skinny_score), skinny_round_iterations=int(f.skinny_round_iterations),
        inner_fairness=bool(f.inner_fairness), initial_guess=str(f.get("initial_guess", "biharmonic")),
        inner_fairness_iterations=(None if f.inner_fairness_iterations is None
                                   else int(f.inner_fairness_iterations)),
        accept_forced_folds=bool(f.get("accept_forced_folds", True)),
        max_dihedral_loop=int(f.get("max_dihedral_loop", 300)), last_resort=str(f.get("last_resort", "dihedral_patch")),
        last_resort_min_angle_deg=float(f.get("last_resort_min_angle_deg", 0.05)),
        reject_crossings=bool(f.get("reject_crossings", True)),
        **optimizer_options(o))


def chart_attributes(state: MeshState, chart) -> np.ndarray | None:
    """Per-chart-vertex values that the new vertices get harmonically: the colours
    (3 channels) then the texture coordinates (2 channels), either when present.  The
    texture coordinates of a chart vertex are the mean of its corners in the chart
    (``chart.tex_uv``); vertices whose corners disagree are seam vertices
    (``chart.tex_seam``)."""
    parts = []
    if state.colors is not None:
        parts.append(state.colors[chart.vertices])
    if chart_texture(state, chart):
        parts.append(chart.tex_uv)
    return np.hstack(parts) if parts else None


def chart_texture(state: MeshState, chart) -> bool:
    """Set ``chart.tex_uv`` and ``chart.tex_seam`` from the mesh's texture; False without one."""
    if state.texture is None:
        return False
    from .texture import vertex_uv
    chart.tex_uv, chart.tex_seam = vertex_uv(chart.F, state.texture.uv[chart.faces], chart.vertices.size)
    return True


def chart_obstacles(state: MeshState, chart, ctx: dict, queries: int | None = None):
    """``obstacles(lo, hi)`` for :func:`~dde.fill.fill_holes_in_chart`: the triangles of
    the mesh outside ``chart`` and of the fills of earlier charts whose bounding boxes
    overlap ``[lo, hi]``, so that a fill passing through another part of the scan (a leg
    next to a cut, the far side of a thin wall) is refused (``fill.reject_crossings``).
    The faces are indexed once per stage (:class:`~dde.geometry.TriangleIndex`, built
    for about ``queries`` queries, by default one per hole); ``ctx["placed"]``: the
    :class:`~dde.geometry.PlacedTriangles` of the stage so far."""
    if "index" not in ctx:  # one query per fill attempt: at least one per hole
        ctx["index"] = TriangleIndex(state.V, state.F, expected_queries=sum(L.kind == "hole" for L in state.loops)
                                     if queries is None else queries)
    index = ctx["index"]
    inside = np.zeros(state.F.shape[0], dtype=bool)
    inside[chart.faces] = True

    def obstacles(lo, hi):
        ids = index.faces_in_box(lo, hi)
        scan = state.V[state.F[ids[~inside[ids]]]]
        obstacles.last_scan = scan.shape[0]  # the scan's triangles first, then the fills' (Crossings.fills)
        return np.concatenate([scan, ctx["placed"].in_box(lo, hi)])
    return obstacles


def _run_charts(state: MeshState, cfg, queue, opts, reasons: dict, ctx: dict, retry: bool) -> None:
    """Fill the holes of the queued charts; failed holes are retried in smaller per-hole
    charts when ``retry``.  ``reasons`` maps every unfilled hole to why."""
    budget = cfg.fill.get("time_budget_s")
    from .progress import Progress
    prog = Progress(len(queue), "dde: charts")
    while queue:  # one iteration per chart (retries included)
        prog.update()
        if budget is not None and time.perf_counter() - ctx["t0"] > float(budget):
            for c in queue:  # the resource guard: the holes left are reported, not attempted
                for h in c.holes:
                    reasons.setdefault(h, f"not attempted: the dde stage's time budget "
                                          f"(fill.time_budget_s={budget}) was used up")
            queue.clear()
            break
        chart = queue.popleft()
        chart.id = len(ctx["done"])
        ctx["done"].append(chart)
        if opts.projection_fallback:  # the last resorts are tried in this chart
            ctx["last_resorts"].update(chart.holes)
        Vc = state.V[chart.vertices]
        att = chart_attributes(state, chart)
        try:
            UV, results = fill_holes_in_chart(Vc, chart.F, chart.hole_loops, attributes=att, options=opts,
                                              vertex_ids=chart.vertices, existing_edges=ctx["keys"],
                                              loops=chart.loops,
                                              obstacles=chart_obstacles(state, chart, ctx) if opts.reject_crossings
                                              else None)
            chart.UV = UV
        except DDEError as exc:
            results = [None] * len(chart.holes)
            for h in chart.holes:
                reasons[h] = f"chart {chart.id} ({chart.strategy}): {type(exc).__name__}: {exc.message}"
        failed = []
        for hid, r in zip(chart.holes, results):
            if isinstance(r, HoleFill):
                _place(state, chart, hid, r, reasons, ctx)
            else:
                if r is not None:
                    reasons[hid] = f"chart {chart.id} ({chart.strategy}): {r.reason}"
                if r is not None and r.resource:  # a resource guard said no: skipped, not retried
                    ctx["refused"].add(hid)
                else:
                    failed.append(hid)
        if failed and retry:
            below = chart.ring_width if chart.strategy == "per_hole" else None
            widths = ring_widths(cfg.charts, below=below)
            if widths:
                new, fails = per_hole_charts(state, failed, widths, len(ctx["done"]) + len(queue))
                queue.extend(new)
                for h, why in fails.items():
                    reasons.setdefault(h, f"no smaller chart: {why}")
                prog.grow(len(new))
    prog.close()


def _place(state: MeshState, chart, hid: int, r: HoleFill, reasons: dict, ctx: dict) -> None:
    """Record the fill ``r`` of hole ``hid`` made in ``chart``: later fills must not cross
    its triangles nor reuse its chords."""
    state.fills.append((chart, hid, r))
    ctx["placed"].add(np.vstack([state.V[chart.vertices], r.points])[r.faces])
    ctx["keys"] = merge_edge_keys(ctx["keys"], new_chord_keys(r.faces, chart.vertices.size, chart.vertices))
    state.loops[hid].chart = chart.id
    reasons.pop(hid, None)


def _close_unchartable(state: MeshState, cfg, opts: FillOptions, reasons: dict, ctx: dict) -> None:
    """The holes that no per-hole chart holds (``Loop.unchartable``), so no chart tried
    their last resorts: closed in the faces around them without DDE
    (:func:`~dde.fill.close_without_chart`), or left open with every reason."""
    filled = {h for _, h, _ in state.fills}
    left = [L.id for L in state.loops if L.kind == "hole" and L.unchartable and L.id not in filled
            and L.id not in ctx["last_resorts"] and L.id not in ctx["refused"]]
    budget = cfg.fill.get("time_budget_s")
    for hid in left:  # one iteration per hole that no chart holds (a few, small)
        why = reasons.get(hid) or state.loops[hid].reason or "no chart"
        if budget is not None and time.perf_counter() - ctx["t0"] > float(budget):
            reasons[hid] = f"{why}; not closed: the dde stage's time budget (fill.time_budget_s={budget}) was used up"
            continue
        chart = rim_chart(state, hid, len(ctx["done"]))
        ctx["done"].append(chart)
        r = close_without_chart(state.V[chart.vertices], chart.F, chart.hole_loops[0], why,
                                attributes=chart_attributes(state, chart), options=opts,
                                vertex_ids=chart.vertices, existing_edges=ctx["keys"],
                                obstacles=chart_obstacles(state, chart, ctx))
        if isinstance(r, HoleFill):
            _place(state, chart, hid, r, reasons, ctx)
            state.loops[hid].reason = ""
        else:
            reasons[hid] = r.reason


def run(state: MeshState, cfg) -> MeshState:
    opts = fill_options(cfg)
    state.fills = []
    reasons: dict = {}
    # edges that a new chord must not duplicate: a chord joins two hole vertices, so only
    # the edges at hole vertices matter (not a sort of every edge of a large mesh)
    at_hole = np.zeros(state.V.shape[0], dtype=bool)
    for L in state.loops:  # one iteration per loop
        if L.kind == "hole":
            at_hole[L.vertices] = True
    ctx = {"keys": edge_keys(state.F[at_hole[state.F].any(axis=1)]), "done": [], "t0": time.perf_counter(),
           "refused": set(), "placed": PlacedTriangles(), "last_resorts": set()}
    # pass 1: LSCM charts only, retried in smaller per-hole charts; pass 2: the holes left,
    # in their per-hole chart, with the fallback parameterizations (planar projection, Tutte)
    strict = dataclasses.replace(opts, projection_fallback=False)
    _run_charts(state, cfg, deque(state.charts), strict, reasons, ctx, retry=bool(cfg.charts.retry_per_hole))
    if opts.projection_fallback and set(reasons) - ctx["refused"]:
        left = sorted(set(reasons) - ctx["refused"])
        new, fails = per_hole_charts(state, left, ring_widths(cfg.charts), len(ctx["done"]))
        _run_charts(state, cfg, deque(new), opts, reasons, ctx, retry=False)
    if opts.projection_fallback:  # as in a chart, the last resorts come after every parameterization
        _close_unchartable(state, cfg, opts, reasons, ctx)
    state.charts = ctx["done"]
    state.report["charts"] = [  # every chart tried, in order (the charts stage's, then retries)
        {"id": c.id, "strategy": c.strategy, "faces": int(c.faces.size), "vertices": int(c.vertices.size),
         "holes": list(c.holes), "ring_width_edges": c.ring_width} for c in state.charts]
    if "index" in ctx:  # the crossing guard's face index: a cost of the mesh, not of a hole
        ix = ctx["index"]
        state.report["crossing_index"] = {"faces": int(ix.F.shape[0]), "queries": ix.queries,
                                          "tree": ix.uses_tree, "seconds": ix.seconds}
    comp = None
    for h, why in reasons.items():  # one iteration per hole left open
        if "cross the surface" in why or "crosses the surface" in why:
            if comp is None:
                comp = face_components(state.F, state.V.shape[0])[1]
            hint = _other_part_hint(state, state.loops[h].vertices, comp)
            why += hint or _self_crossing_hint(state, state.loops[h].vertices)
        elif "flipped or collapsed" in why or "overlaps the chart" in why or "folds over" in why:
            why += _self_crossing_hint(state, state.loops[h].vertices)
        state.loops[h].reason = why
    return state


SELF_CROSSING_RINGS = 3  # face rings around a hole left open where the scan's own crossings are counted


def _self_crossing_hint(state: MeshState, loop: np.ndarray) -> str:
    """For a hole left open because its fills cross the surface, fold or flip: when the
    scan's own faces within :data:`SELF_CROSSING_RINGS` rings of the hole cross each
    other, the hint that the surface there is already self-intersecting (a folded or
    doubled sheet: 8 of the 9 holes of the Snowden bust left open sit in one, 2 to 65
    crossing pairs), which no fill in it can avoid; else ``""``."""
    ids = ring_face_ids(state.F, state.V.shape[0], np.asarray(loop, dtype=np.int64), SELF_CROSSING_RINGS,
                        state.vertex_faces())
    if ids.size < 2:
        return ""
    a, _ = crossing_pairs(state.V, np.zeros((0, 3), dtype=np.int64), state.F[ids])
    if a.size == 0:
        return ""
    return (f"; the scan crosses itself around this hole ({a.size} pairs of its own faces within "
            f"{SELF_CROSSING_RINGS} rings cross each other): repair the self-intersections first (for example "
            "MeshLab's 'Select Self Intersecting Faces' and delete them, or pymeshfix), or keep crossing fills "
            "with fill.reject_crossings=false")


def _other_part_hint(state: MeshState, loop: np.ndarray, comp: np.ndarray) -> str:
    """For a hole left open because its closures cross the surface: when a fan over
    its outline crosses only faces of other pieces of the mesh (edge-connected
    components), the hint that a separate part passes through the hole (a model
    assembled from parts: a tusk or a leg pushed into the body), which no fill can avoid;
    else ``""``."""
    loop = np.asarray(loop, dtype=np.int64)
    X = np.vstack([state.V, state.V[loop].mean(axis=0)])
    fan = np.c_[loop, np.roll(loop, -1), np.full(loop.size, state.V.shape[0])]
    _, hit = crossing_pairs(X, state.F, fan)
    hit = hit[hit < state.F.shape[0]]
    own = np.unique(comp[np.flatnonzero(np.isin(state.F, loop).any(axis=1))])
    crossed = np.unique(comp[hit])
    others = np.setdiff1d(crossed, own)
    if hit.size == 0 or others.size != crossed.size:
        return ""
    faces = int(np.isin(comp, others).sum())
    return (f"; a separate part of the mesh passes through this hole ({others.size} other piece"
            f"{'s' if others.size > 1 else ''}, {faces} faces: a fan over the outline crosses only it): join the parts first "
            "(a boolean union), or keep a crossing fill with fill.reject_crossings=false")
