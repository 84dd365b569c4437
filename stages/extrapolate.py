"""Stage *extrapolate*: extend borders beyond the scan, or move them to a drawn outline.

Runs after *merge*, on the mesh whose holes are filled.  For every selected border (a
loop the *holes* stage left open), a ring chart of ``chart_rings`` face rings (a count
of edges; shrunk or grown until it is a disc with holes, as the per-hole charts) is
cut around it and parameterized with LSCM, the border made its outer boundary;
:func:`dde.extrapolate.extend_border` then adds the band:

* ``mode: offset``: the border moves outward by ``distance_rel_diag`` (relative to the
  bounding-box diagonal) or ``distance_mean_edges`` (in mean edge lengths), in 3D;
* ``mode: polygon``: the border moves to the closed polygon of ``polygon_file`` (JSON
  ``{"polygon_uv": [[u, v], ...]}``, optionally with ``"border": <loop id>`` and
  ``"chart_rings": <w>``, the chart's width from the export; or CSV with two columns
  ``u,v``) given in the chart's parameter space: extrapolated where it lies outside
  the old border, cropped where it lies inside;
* ``mode: none``: nothing is added (with ``export_charts: true`` the charts are
  exported all the same: the way to get the parameter space to draw a polygon in).

``borders``: ``all`` (every border), ``longest`` (the longest of each component), or a
list of loop ids (the ``loops`` of ``report.json``).

``export_charts: true`` writes ``charts/border_<id>.json`` (the chart's width
``chart_rings``, vertex ids, uv coordinates ``chart_uv``, faces, the border in uv
``border_uv`` and, after an extension, the new border ``new_border_uv``) and
``charts/border_<id>.png`` (a plot of the chart in parameter space: edges grey, the
border red, the new border blue) into the run directory.

Old vertices never move; cropped faces are removed, and vertices no face uses any more
are dropped (the report counts them).  The result is checked like the merge:
edge-manifold and consistently oriented around the new faces.
"""
from __future__ import annotations

import csv
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from dde.errors import (ConfigError, DDEError, InputError, ParameterizationError, ResourceError,
                        TriangulationError)
from dde.extrapolate import ExtendOptions, chart_parameterization, extend_border, trimmed_chart_parameterization
from dde.fill import surface_crossings
from dde.skinny import distance_to_polygon
from dde.geometry import PlacedTriangles, vertex_normals
from dde.topology import edge_face_counts, face_components
from .charts import per_hole_charts
from .dde import chart_obstacles, chart_texture, optimizer_options
from .merge import check_new_faces, new_face_texture
from .io import write_json, write_png
from .state import MeshState

MODES = ("none", "offset", "polygon")


def extend_options(cfg) -> ExtendOptions:
    e, o = cfg.extrapolate, cfg.optimize
    return ExtendOptions(
        area_scale=float(e.area_scale), local_rings=int(e.local_rings), min_angle_deg=float(e.min_angle_deg),
        max_new_vertices=int(e.max_new_vertices), spacing_scale=float(e.spacing_scale),
        smooth_iterations=int(e.smooth_iterations), margin_rel_spacing=float(e.margin_rel_spacing),
        extrapolation_neighbours=int(e.extrapolation_neighbours), initial_guess=str(e.initial_guess),
        calibration_iterations=int(e.calibration_iterations), side=str(e.side),
        min_new_angle_deg=float(e.min_new_angle_deg), skinny_max_rounds=int(e.skinny_max_rounds),
        skinny_round_iterations=int(e.skinny_round_iterations), bite_max_rings=int(e.get("bite_max_rings", 3)),
        bite_max_fraction=float(e.get("bite_max_fraction", 0.02)),
        # the band's minimizations start from an extrapolation, far from the minimum: their
        # own SQP warm start (README, Extending borders: 1.6-3.1x faster on face000's long border)
        **{**optimizer_options(o), "warm_start_sqp_iterations": int(e.get("warm_start_sqp_iterations", 0))})


def select_borders(state: MeshState, spec) -> list[int]:
    """Loop ids of the borders to extend: ``all``, ``longest`` (per component) or ids."""
    borders = [L for L in state.loops if L.kind == "border"]
    if isinstance(spec, str):
        s = spec.lower()
        if s == "all":
            return [L.id for L in borders]
        if s == "longest":
            best: dict = {}
            for L in borders:
                if L.component not in best or L.perimeter > best[L.component].perimeter:
                    best[L.component] = L
            return sorted(L.id for L in best.values())
        raise ConfigError(f"extrapolate.borders must be all, longest or a list of loop ids, got {spec!r}")
    ids = [int(x) for x in spec]
    known = {L.id: L for L in state.loops}
    for i in ids:
        if i not in known:
            raise ConfigError(f"extrapolate.borders: no loop {i} (loops are 0..{len(state.loops) - 1}, "
                              "see `loops` in report.json)")
        if known[i].kind != "border":
            raise ConfigError(f"extrapolate.borders: loop {i} is a hole (filled: {known[i].filled}), "
                              "not a border; see holes.* for the policy")
    return ids


def listed_borders(cfg) -> list[int]:
    """The loop ids that ``extrapolate.borders`` lists (none for all / longest, or when
    ``extrapolate.mode`` is none), which the *holes* stage makes borders."""
    e = cfg.get("extrapolate")
    if e is None or str(e.get("mode", "none")) == "none" or isinstance(e.get("borders"), str):
        return []
    try:
        return [int(x) for x in e.borders]
    except (TypeError, ValueError):
        raise ConfigError(f"extrapolate.borders must be all, longest or a list of loop ids, "
                          f"got {e.borders!r}") from None


def distance_model_units(state: MeshState, e) -> tuple[float, str]:
    rel = e.get("distance_rel_diag")
    edges = e.get("distance_mean_edges")
    if (rel is None) == (edges is None):
        raise ConfigError("set exactly one of extrapolate.distance_rel_diag and "
                          "extrapolate.distance_mean_edges (the other null)")
    if rel is not None:
        return float(rel) * state.diag, f"{float(rel):g} x the bounding-box diagonal"
    return float(edges) * state.mean_edge_length, f"{float(edges):g} mean edge lengths"


def load_polygon(path: str) -> tuple[np.ndarray, int | None, int | None]:
    """A border polygon file: JSON ``{"polygon_uv": [[u, v], ...], "border": id?,
    "chart_rings": w?}`` (``"uv"`` is accepted for ``"polygon_uv"``) or CSV of ``u,v``
    rows (a header line is allowed).  Returns ``(uv, border id or None, chart rings or
    None)``."""
    p = Path(str(path))
    if not p.is_file():
        raise InputError("border polygon file not found", str(p))
    try:
        if p.suffix.lower() == ".json":
            d = json.loads(p.read_text(encoding="utf-8"))
            if isinstance(d, dict):
                uv = np.asarray(d["polygon_uv"] if "polygon_uv" in d else d["uv"], dtype=np.float64)
                bid, rings = d.get("border"), d.get("chart_rings")
            else:
                uv, bid, rings = np.asarray(d, dtype=np.float64), None, None
        else:
            rows = [r for r in csv.reader(p.read_text(encoding="utf-8").splitlines()) if r]
            if rows and not _is_number(rows[0][0]):
                rows = rows[1:]
            uv = np.asarray([[float(r[0]), float(r[1])] for r in rows], dtype=np.float64)
            bid, rings = None, None
    except (ValueError, KeyError, IndexError, TypeError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read the border polygon: {type(exc).__name__}: {exc}", str(p)) from None
    if uv.ndim != 2 or uv.shape[1] != 2 or uv.shape[0] < 3 or not np.all(np.isfinite(uv)):
        raise InputError(f"the border polygon must be 3 or more finite (u, v) points, got shape {uv.shape}",
                         str(p))
    return uv, (None if bid is None else int(bid)), (None if rings is None else int(rings))


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def chart_widths(e) -> list[int]:
    w0, lo, hi = int(e.chart_rings), int(e.min_chart_rings), int(e.max_chart_rings)
    return [w for w in list(range(min(w0, hi), lo - 1, -1)) + list(range(max(w0, lo) + 1, hi + 1)) if w >= 1]


def plot_chart(UV: np.ndarray, F: np.ndarray, border: np.ndarray, outline: np.ndarray | None,
               size: int = 900) -> tuple[np.ndarray, list]:
    """An ``(size, size, 3)`` image of a chart in parameter space (edges grey, border
    red, new border blue) and the uv bounds ``[u0, v0, u1, v1]`` of the image."""
    pts = UV if outline is None else np.vstack([UV, outline])
    lo, hi = pts.min(0), pts.max(0)
    span = float(np.max(hi - lo)) * 1.05 or 1.0
    c = 0.5 * (lo + hi)
    u0, v0 = c - 0.5 * span
    img = np.full((size, size, 3), 255, dtype=np.uint8)

    def to_px(P):
        x = (P[:, 0] - u0) / span * (size - 1)
        y = (1.0 - (P[:, 1] - v0) / span) * (size - 1)
        return np.c_[x, y]

    def draw(A, B, colour):  # segments A[i] -> B[i], sampled per pixel, vectorized
        a, b = to_px(A), to_px(B)
        n = np.maximum(np.ceil(np.linalg.norm(b - a, axis=1)).astype(np.int64), 1) + 1
        seg = np.repeat(np.arange(a.shape[0]), n)
        t = (np.arange(seg.size) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n - 1, n)
        p = np.rint(a[seg] + t[:, None] * (b[seg] - a[seg])).astype(np.int64)
        ok = (p[:, 0] >= 0) & (p[:, 0] < size) & (p[:, 1] >= 0) & (p[:, 1] < size)
        img[p[ok, 1], p[ok, 0]] = colour

    E = np.unique(np.sort(np.r_[F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], axis=1), axis=0)
    draw(UV[E[:, 0]], UV[E[:, 1]], (170, 170, 170))
    for P, col in ((UV[border], (220, 30, 30)), (outline, (30, 60, 220))):
        if P is not None:
            for d in (-1, 0, 1):  # three pixels wide
                draw(P + d * span / size, np.roll(P, -1, axis=0) + d * span / size, col)
    return img, [float(u0), float(v0), float(u0 + span), float(v0 + span)]


def export_chart(out_dir: Path, bid: int, chart, UV: np.ndarray, loop: np.ndarray, kind: str,
                 ext=None, cfg_note: dict | None = None) -> dict:
    folder = Path(out_dir) / "charts"
    outline = None if ext is None else ext.outline_uv
    img, bounds = plot_chart(UV, chart.F, loop, outline)
    png = write_png(folder / f"border_{bid}.png", img)
    data = {"border": bid, "parameterization": kind, "chart_ring_width_edges": chart.ring_width,
            "config": cfg_note or {},
            "note": "uv of the chart in which extrapolate=polygon reads a border polygon; the same "
                    "config (chart_rings) gives the same chart",
            "chart_rings": chart.ring_width,
            "vertex_ids": chart.vertices, "chart_uv": UV, "faces": chart.F, "border_local": loop,
            "border_uv": UV[loop], "png": png.name, "png_uv_bounds": bounds,
            "new_border_uv": outline}
    js = write_json(folder / f"border_{bid}.json", data)
    return {"json": str(js), "png": str(png)}


def run(state: MeshState, cfg, *, out_dir: Path | None = None, given_polygon=None,
        prepared: dict | None = None) -> MeshState:
    """Extend or move the selected borders (see the module docstring).

    ``given_polygon``: in polygon mode, ``(uv, border id or None, chart rings or None)`` to use
    instead of reading ``polygon_file`` (what :func:`load_polygon` returns; the border
    editor, :mod:`stages.edit`, passes the polygon it holds).  ``prepared``: border id ->
    the chart and parameterization :func:`prepare_border` computed for it, reused
    instead of cutting and parameterizing the chart again (the same arrays, so the same
    result).  ``state`` is updated in place and returned.
    """
    e = cfg.get("extrapolate")
    mode = "none" if e is None else str(e.mode)
    if mode not in MODES:
        raise ConfigError(f"extrapolate.mode must be one of {MODES}, got {mode!r}")
    export = bool(e.get("export_charts", False)) if e is not None else False
    rep: dict = {"mode": mode, "borders": []}
    state.report["extrapolation"] = rep
    if mode == "none" and not export:
        return state
    ids = select_borders(state, e.borders)
    polygon, poly_border, poly_rings = None, None, None
    if mode == "polygon":
        polygon, poly_border, poly_rings = (given_polygon if given_polygon is not None
                                                 else load_polygon(e.polygon_file))
        if poly_border is not None:
            if e.borders != "longest" and not (len(ids) == 1 and ids[0] == poly_border):
                raise ConfigError(f"the polygon file names border {poly_border}, extrapolate.borders "
                                  f"selects {ids}")
            ids = select_borders(state, [poly_border])
        if len(ids) != 1:
            raise ConfigError(f"extrapolate=polygon moves one border, {len(ids)} are selected "
                              f"({ids}): set extrapolate.borders=[<id>] or name it in the polygon file")
    dist, dist_note = (None, "")
    if mode == "offset":
        dist, dist_note = distance_model_units(state, e)
        rep["distance"] = dist
        rep["distance_unit"] = dist_note
    opts = extend_options(cfg)
    n0, m0 = state.V.shape[0], state.F.shape[0]
    _, state.face_component = face_components(state.F, n0)
    Vs, Fs, Cs, groups = [state.V], [state.F], [], []
    removed = np.zeros(m0, dtype=bool)
    base, mbase = n0, m0
    exts, tex_parts = [], []
    budget = e.get("time_budget_s")
    rep["time_budget_s"] = budget
    # the crossing guard: the mesh's faces indexed once (on the first query), the bands so far
    guard = {"placed": PlacedTriangles(), "queries": len(ids)} if bool(e.get("reject_crossings", True)) else None
    t0 = time.perf_counter()

    def out_of_time() -> bool:
        return budget is not None and time.perf_counter() - t0 > float(budget)

    for bid in ids:  # one iteration per border
        L = state.loops[bid]
        rec = {"id": bid, "edges": L.edges, "perimeter": L.perimeter, "extended": False}
        rep["borders"].append(rec)
        if out_of_time():
            # the resource guard: the borders left are reported, not attempted
            rec["reason"] = (f"not attempted: the extrapolate stage's time budget "
                             f"(extrapolate.time_budget_s={budget}) was used up")
            rec["attempts"] = []
            continue
        got = _extend_one(state, bid, e, mode, dist, polygon, opts, poly_rings if mode == "polygon" else None,
                          (prepared or {}).get(bid), guard, out_of_time)
        rec["attempts"] = got["attempts"]
        if "chart" in got:
            chart, loop, Vc, UV, kind = got["chart"], got["loop"], got["V"], got["UV"], got["kind"]
            rec.update({"chart_ring_width_edges": chart.ring_width, "chart_faces": int(chart.F.shape[0])})
            if export and out_dir is not None:
                rec["export"] = export_chart(out_dir, bid, chart, UV, loop, kind, got.get("ext"),
                                             {"chart_rings": int(chart.ring_width)})
        ext = got.get("ext")
        if ext is None and mode != "none":
            tried = [a["reason"] for a in got["attempts"] if not a["reason"].startswith("not attempted")]
            rec["reason"] = (tried[-1] if tried else "no chart") + "".join(
                f"; other chart widths {a['reason']}" for a in got["attempts"] if a["reason"].startswith("not attempted"))
            if mode == "polygon":  # the one border the user asked for: a failure is an error
                raise TriangulationError(f"border {bid} could not be moved to the polygon: {rec['reason']}",
                                         str(state.path))
        if ext is None:
            continue
        k = ext.points.shape[0]
        gmap = np.concatenate([chart.vertices, base + np.arange(k)])
        newF = gmap[ext.faces]
        Vs.append(ext.points)
        Fs.append(newF)
        if state.colors is not None:
            Cs.append(np.clip(ext.attributes[:, :3], 0.0, 1.0) if ext.attributes is not None
                      else np.full((k, 3), 0.5))
        if state.texture is not None:
            rim = (L.halfedges if not (ext.removed_faces.any() or "bites" in got)
                   else np.zeros(0, dtype=np.int64))
            uv, mat, how = new_face_texture(state, chart, ext.faces, ext.linear_attributes, rim, clamp=True)
            tex_parts.append((uv, mat))
            rec["texture"] = how
        groups.append(mbase + np.arange(newF.shape[0]))
        removed[chart.faces[ext.removed_faces]] = True
        if "bites" in got:  # the border's defects bitten out before the extension
            removed[got["trimmed_faces"]] = True
            rec["bites"] = got["bites"]
        ext.chart_V = Vc  # for the report's pictures
        if guard is not None:  # later bands must not cross this one
            guard["placed"].add(np.vstack([Vc, ext.points])[ext.faces])
        exts.append((bid, chart, ext))
        base += k
        mbase += newF.shape[0]
        rec.update(_quality(Vc, chart.F, loop, ext, state.diag))
        rec.update({"extended": True, "parameterization": ext.parameterization,
                    "new_vertices": int(k), "new_faces": int(newF.shape[0]),
                    "removed_faces": int(ext.removed_faces.sum()) + int(got.get("bites", {}).get("trimmed_faces", 0)),
                    "target_area_uv": ext.target_area,
                    "optimizer": ext.optimizer.summary() if ext.optimizer is not None else None,
                    **{kk: v for kk, v in ext.info.items() if kk not in ("new_vertices", "removed_faces")}})
        L.reason = (L.reason + "; " if L.reason else "") + f"extended ({mode})"
    if guard is not None and "index" in guard:
        ix = guard["index"]
        rep["crossing_index"] = {"faces": int(ix.F.shape[0]), "queries": ix.queries, "tree": ix.uses_tree,
                                 "seconds": ix.seconds}
    if not exts:
        return state
    V = np.vstack(Vs)
    F = np.vstack(Fs).astype(np.int64)
    colors = np.vstack([state.colors] + Cs) if state.colors is not None else None
    new_mask = np.zeros(F.shape[0], dtype=bool)
    new_mask[m0:] = True
    if state.new_faces is not None:
        new_mask[:m0] = state.new_faces
    old_groups = list(state.new_face_groups or [])
    keep = np.r_[~removed, np.ones(F.shape[0] - m0, dtype=bool)]
    check_new_faces(V.shape[0], F[keep], int((~removed).sum()), "border extension", state.path)
    normals = None
    if state.normals is not None:  # old vertices keep theirs, except along the extended borders
        Nv = vertex_normals(V, F[keep])
        normals = np.vstack([state.normals, Nv[n0:]])
        touched = np.unique(F[m0:].reshape(-1))
        normals[touched] = Nv[touched]
    tex = state.texture
    if tex is not None and tex_parts:
        tex = tex.append(np.concatenate([u for u, _ in tex_parts]), np.concatenate([m for _, m in tex_parts]))
    if removed.any():  # a crop: drop the faces, then the vertices nothing uses
        fidx = np.cumsum(keep) - 1
        F = F[keep]
        new_mask = new_mask[keep]
        tex = tex.take(np.nonzero(keep)[0]) if tex is not None else None
        old_groups = [fidx[g[keep[g]]] for g in old_groups]
        groups = [fidx[g] for g in groups]
        used = np.zeros(V.shape[0], dtype=bool)
        used[F.reshape(-1)] = True
        vmap = np.cumsum(used) - 1
        F = vmap[F]
        rep["dropped_vertices"] = int((~used).sum())
        V = V[used]
        colors = colors[used] if colors is not None else None
        normals = normals[used] if normals is not None else None
    state.normals = normals
    state.V, state.F, state.colors = V, F, colors
    state.texture = tex
    state.new_faces = new_mask
    state.new_face_groups = old_groups + groups
    state.extensions = exts
    rep["new_vertices"] = int(sum(x.points.shape[0] for _, _, x in exts))
    rep["removed_faces"] = int(removed.sum())
    return state


def border_chart(state: MeshState, bid: int, w: int):
    """The ring chart of ``w`` face rings (a count of edges) around border ``bid``:
    ``(chart, "ok")``, or ``(None, reason)`` when that width gives no valid chart."""
    charts, fails = per_hole_charts(state, [bid], [w], 0)
    if not charts:
        return None, f"no chart: {fails.get(bid, 'no valid chart')}"
    return charts[0], "ok"


def prepare_border(state: MeshState, bid: int, w: int, opts: ExtendOptions, bite: bool = False,
                   force_bite: str | None = None, chart=None) -> tuple[dict | None, str]:
    """The ring chart of ``w`` face rings (a count of edges) around border ``bid`` and its
    parameterization (:func:`dde.extrapolate.chart_parameterization`): ``({"chart",
    "loop", "V", "UV", "kind"}, "ok")``, or ``(None, reason)``.  Needs
    ``state.face_component`` (set by :func:`run`, or by the caller).

    ``bite`` (offset mode, ``extrapolate.bite_max_rings`` > 0): when no parameterization
    of the chart is usable, the border's defects are bitten out
    (:func:`dde.extrapolate.trimmed_chart_parameterization`; also the pinched vertices the
    border passes twice); ``force_bite``: the reason to bite without trying the whole
    chart (its band made non-manifold edges at such a vertex).  The chart returned is then
    the trimmed one, with ``"full_chart"`` (the chart before the bites),
    ``"trimmed_faces"`` (the global ids of the faces bitten out, which the stage
    removes) and ``"bites"`` (for the report).  ``chart``: the :func:`border_chart` of
    that width when the caller has it."""
    if chart is None:
        chart, why = border_chart(state, bid, w)
        if chart is None:
            return None, why
    loop = chart.hole_loops[0]
    Vc = state.V[chart.vertices]
    if force_bite:
        return _bitten(chart, loop, Vc, opts, f"TriangulationError: {force_bite}")
    try:
        UV, kind, side = chart_parameterization(Vc, chart.F, loop, rings=opts.local_rings, side=opts.side)
    except DDEError as exc:
        reason = f"{type(exc).__name__}: {exc.message}"
        if bite and opts.bite_max_rings > 0 and isinstance(exc, (ParameterizationError, TriangulationError)):
            return _bitten(chart, loop, Vc, opts, reason)
        return None, reason
    return {"chart": chart, "loop": loop, "V": Vc, "UV": UV, "kind": kind}, "ok"


def _bitten(chart, loop: np.ndarray, Vc: np.ndarray, opts: ExtendOptions, reason: str) -> tuple[dict | None, str]:
    """:func:`prepare_border`'s result for ``chart`` with its border's defects bitten out
    (:func:`dde.extrapolate.trimmed_chart_parameterization`), ``reason`` saying why the
    whole chart would not do; ``(None, reason + why no bite does)`` when none does."""
    try:
        T = trimmed_chart_parameterization(Vc, chart.F, loop, rings=opts.local_rings, side=opts.side,
                                           max_bite_rings=opts.bite_max_rings,
                                           max_trim_fraction=opts.bite_max_fraction, ids=chart.vertices)
    except DDEError as exc:
        return None, f"{reason}; {exc.message}"
    trimmed = replace(chart, faces=chart.faces[T.kept], vertices=chart.vertices[T.vertices], F=T.F,
                      hole_loops=[T.loop], loops=None, UV=None, tex_uv=None, tex_seam=None)
    bites = {"rings": T.rings, "defect_vertices": int(T.seeds.size), "trimmed_faces": T.trimmed_faces,
             "why": reason}
    return {"chart": trimmed, "loop": T.loop, "V": T.V, "UV": T.UV, "kind": T.kind, "full_chart": chart,
            "trimmed_faces": chart.faces[~T.kept], "bites": bites}, "ok"


def _extend_one(state: MeshState, bid: int, e, mode: str, dist, polygon, opts, rings=None,
                prepared: dict | None = None, guard: dict | None = None,
                out_of_time=None) -> dict:
    """Chart, parameterize and extend one border, trying the chart widths in turn: a
    ring too narrow puts the caps of :func:`dde.extrapolate.capped_lscm` next to the
    border, one too wide can overlap itself.  Returns the last chart tried and the
    extension (``None`` on failure), with every attempt's reason.  A ``prepared`` chart
    (:func:`prepare_border`) is used as it is, without trying widths.

    ``guard`` (``extrapolate.reject_crossings``): an extension whose new triangles cross
    the chart's faces that it keeps, the rest of the mesh, the bands placed so far
    (``guard["placed"]``) or each other fails its attempt (:func:`dde.fill.surface_crossings`,
    the test of the hole fills), so the next width is tried; the mesh's faces are indexed
    once, in ``guard["index"]``.

    ``out_of_time()``: true once the stage's time budget is used up; the widths not
    started by then are recorded as not attempted (the budget's semantics for the
    borders, applied to the attempts of one border).  Every attempt records its
    ``seconds``."""
    attempts: list = []
    out: dict = {"attempts": attempts}
    widths = chart_widths(e)
    if mode == "polygon":  # the polygon is drawn in one chart's parameter space: that chart only
        widths = [int(rings or e.chart_rings)]
    if prepared is not None:
        widths = [int(prepared["chart"].ring_width)]
    bite = mode == "offset"
    queue = [(w, None) for w in widths]  # (width, reason to bite without trying the whole chart)
    tried: dict = {}  # (chart faces, forced bite) -> (width, reason) of the attempts that failed
    while queue:  # a handful of widths, and at most one bitten retry each
        if attempts and out_of_time is not None and out_of_time():
            attempts.append({"chart_rings": [w for w, _ in queue], "seconds": 0.0,
                             "reason": (f"not attempted: the extrapolate stage's time budget "
                                        f"(extrapolate.time_budget_s={e.get('time_budget_s')}) was used up")})
            break
        w, force = queue.pop(0)
        t_att = time.perf_counter()
        key = None
        if prepared is not None:
            got, reason = prepared, "ok"
        else:
            chart, reason = border_chart(state, bid, w)
            if chart is not None:
                # a width whose chart has the faces of one tried already (a small island: every
                # width gives the whole of it) would give the same result: not computed again
                key = (chart.faces.tobytes(), force)
                if key in tried:
                    w0, why0 = tried[key]
                    attempts.append({"chart_rings": w, "seconds": time.perf_counter() - t_att,
                                     "reason": f"the same chart as at {w0} rings: {why0}"})
                    continue
            got, reason = ((None, reason) if chart is None
                           else prepare_border(state, bid, w, opts, bite=bite, force_bite=force, chart=chart))
        if got is None:
            attempts.append({"chart_rings": w, "reason": reason, "seconds": time.perf_counter() - t_att})
            if key is not None:
                tried[key] = (w, reason)
            continue
        out.update(got)
        if mode == "none":
            return out
        chart, loop, Vc, UV, kind = got["chart"], got["loop"], got["V"], got["UV"], got["kind"]
        chart_texture(state, chart)
        att = state.colors[chart.vertices] if state.colors is not None else None
        try:
            ext = extend_border(Vc, chart.F, loop, UV=UV, uv_kind=kind, distance=dist,
                                polygon_uv=polygon, attributes=att, linear_attributes=chart.tex_uv,
                                options=opts)
            bad = _band_nonmanifold_edges(state, chart, ext)
            if bad:  # a border through a pinched vertex: the band joined both of its copies
                why = (f"the band makes {bad} non-manifold edge(s) at a pinched vertex the border "
                       "passes twice")
                if bite and opts.bite_max_rings > 0 and prepared is None and force is None and "bites" not in got:
                    queue.insert(0, (w, why))
                raise TriangulationError(why)
            if guard is not None:
                # the faces bitten out are not obstacles: they go
                crossing = surface_crossings(Vc, chart.F[~ext.removed_faces], ext.points, ext.faces,
                                             chart_obstacles(state, got.get("full_chart", chart), guard,
                                                             guard["queries"]))
                if crossing:
                    raise TriangulationError(f"the band would cross the surface ({crossing.text()}; "
                                             "extrapolate.reject_crossings)")
            out["ext"] = ext
            attempts.append({"chart_rings": w, "reason": "ok", "seconds": time.perf_counter() - t_att})
            return out
        except DDEError as exc:
            attempts.append({"chart_rings": w, "reason": f"{type(exc).__name__}: {exc.message}",
                             "seconds": time.perf_counter() - t_att})
            if key is not None:
                tried[key] = (w, attempts[-1]["reason"])
            if isinstance(exc, ResourceError):  # a resource guard said no: other widths would too
                break
    return out


def _band_nonmanifold_edges(state: MeshState, chart, ext) -> int:
    """The edges, in mesh ids, that an extension's new faces would give three or more
    faces or two in the same direction (with the chart's faces it keeps): where the band
    joins both copies of a pinched vertex that the border passes twice.  0 when the
    border passes no mesh vertex twice (the chart's faces are the mesh's there)."""
    loop_ids = chart.vertices[chart.hole_loops[0]]
    if np.unique(loop_ids).size == loop_ids.size:
        return 0
    gmap = np.concatenate([chart.vertices, state.V.shape[0] + np.arange(ext.points.shape[0])])
    F = np.vstack([state.F[chart.faces[~ext.removed_faces]], gmap[ext.faces]])
    ec = edge_face_counts(F)
    return int(ec["non_manifold_edges"] + ec["misoriented_edges"])


def _quality(Vc: np.ndarray, Fc: np.ndarray, loop: np.ndarray, ext, diag: float) -> dict:
    """What the report says about one extension: how far the border moved in 3D (the
    distance of every new-border vertex to the old border), the conformal distortion
    and the minimum angle of the new faces, and flips in parameter space."""
    from dde.metrics import conformal_distortion, summarize, triangle_min_angles
    from dde.parameterize import signed_areas

    m = ext.outline_uv.shape[0]
    moved = distance_to_polygon(ext.points[:m], Vc[loop]) if ext.removed_faces.sum() == 0 else None
    Xall = np.vstack([Vc, ext.points])
    UVall = np.vstack([ext.chart_uv, ext.uv])
    out = {"conformal_distortion_new_faces": summarize(conformal_distortion(Xall, UVall, ext.faces)),
           "new_triangle_min_angle_deg": summarize(triangle_min_angles(Xall, ext.faces)),
           "flipped_uv_triangles": int(np.sum(signed_areas(UVall, ext.faces) <= 0))}
    if moved is not None:
        out["border_moved"] = {"median": float(np.median(moved)), "min": float(moved.min()),
                               "max": float(moved.max()), "median_rel_diag": float(np.median(moved)) / diag}
    return out
