"""Stage *blend*: join scan fragments separated by thin gaps into one surface.

Runs after *cleanup* and before *holes*, so the later stages see the joined mesh: the
holes inside the fragments, and the holes that a gap region leaves where three
fragments meet, are filled in the same run, and the joined outer outline is a border.
:func:`dde.blend.blend_group` does the work (Lévy 2003, §1.2 and Figure 6):

* ``mode: auto``: the edge-connected components with at least ``min_fragment_faces``
  faces whose borders come within ``max_gap_rel_diag`` (relative to the bounding-box
  diagonal) or ``max_gap_mean_edges`` (in mean edge lengths) of each other are grouped;
  each group is mapped to one parameter space (each fragment's LSCM placed by the
  similarity that best fits its projection on the group's principal plane, weighted
  toward the gaps), the gaps are triangulated there and the new vertices minimize the
  MES energy with every old vertex fixed;
* ``mode: manual``: one group, the components and 2D similarities of ``placement_file``
  (JSON ``{"fragments": [{"component": c, "scale": s, "rotation_deg": a,
  "translation": [u, v]}, ...]}``), applied to each fragment's own map (the
  ``uv_own`` of ``blend/placement_<i>.json``, which an ``auto`` run writes in this
  form, so it can be edited and run again);
* ``mode: none``: nothing (the default).

Component ids are those of ``blend.components`` in ``report.json`` (edge-connected
components of the cleaned mesh, numbered by their first face).  ``auto`` blends one group
at a time on the mesh as the previous blends left it; a group that fails is retried pair
by pair (nearest first).  What cannot be blended is reported with its reason and left
as it was (``manual``: an error).  Old
vertices never move; a fragment whose faces are oriented against the others is
reversed (reported).  The result is checked: edge-manifold and consistently oriented
around the new faces.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from dde.blend import BlendOptions, Similarity, blend_group, fragment_groups
from dde.errors import ConfigError, DDEError, InputError
from dde.geometry import vertex_normals
from dde.topology import face_components
from .dde import optimizer_options, with_deadline
from .io import write_json
from .merge import check_new_faces
from .state import MeshState

MODES = ("none", "auto", "manual")


def max_gap_model_units(state: MeshState, b) -> tuple[float, str]:
    rel, edges = b.get("max_gap_rel_diag"), b.get("max_gap_mean_edges")
    if (rel is None) == (edges is None):
        raise ConfigError("set exactly one of blend.max_gap_rel_diag and blend.max_gap_mean_edges (the other null)")
    if rel is not None:
        return float(rel) * state.diag, f"{float(rel):g} x the bounding-box diagonal"
    return float(edges) * state.mean_edge_length, f"{float(edges):g} mean edge lengths"


def blend_options(cfg, max_gap: float) -> BlendOptions:
    b = cfg.blend
    return BlendOptions(
        max_gap=float(max_gap), closing_scale=float(b.closing_scale), gap_weight_scale=float(b.gap_weight_scale),
        area_scale=float(b.area_scale), local_rings=int(b.local_rings), min_angle_deg=float(b.min_angle_deg),
        max_new_vertices=int(b.max_new_vertices), spacing_scale=float(b.spacing_scale),
        margin_rel_spacing=float(b.margin_rel_spacing), min_new_angle_deg=float(b.min_new_angle_deg),
        **optimizer_options(cfg.optimize))


def load_placement(path) -> dict:
    """A manual placement file: ``{component: Similarity}``, in the file's order."""
    p = Path(str(path))
    if not p.is_file():
        raise InputError("blend placement file not found", str(p))
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
        out = {}
        for rec in d["fragments"]:  # one per fragment (a few)
            t = [float(x) for x in rec.get("translation", [0.0, 0.0])]
            sim = Similarity(float(rec.get("scale", 1.0)), float(rec.get("rotation_deg", 0.0)), (t[0], t[1]))
            if len(t) != 2 or not (sim.scale > 0 and np.isfinite([sim.scale, sim.rotation_deg, *t]).all()):
                raise ValueError(f"component {rec.get('component')}: the scale must be positive and finite, "
                                 "the translation two finite numbers")
            out[int(rec["component"])] = sim
    except (ValueError, KeyError, TypeError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read the blend placement: {type(exc).__name__}: {exc}", str(p)) from None
    if len(out) < 2:
        raise InputError(f"the blend placement lists {len(out)} fragment(s); a blend joins two or more", str(p))
    return out


def export_placement(out_dir: Path, i: int, res) -> str:
    data = {"note": "uv' = scale * R(rotation_deg) * uv_own + translation per fragment; edit and pass as "
                    "blend=manual blend.placement_file=<this file>",
            "fragments": [{"component": f.component, **f.placement.as_dict(), "parameterization": f.parameterization,
                           "flipped": f.flipped, "vertex_ids": f.vertices, "faces": f.F, "uv_own": f.uv_own}
                          for f in res.fragments]}
    return str(write_json(Path(out_dir) / "blend" / f"placement_{i}.json", data))


def run(state: MeshState, cfg, *, out_dir: Path | None = None) -> MeshState:
    b = cfg.get("blend")
    mode = "none" if b is None else str(b.mode)
    if mode not in MODES:
        raise ConfigError(f"blend.mode must be one of {MODES}, got {mode!r}")
    rep: dict = {"mode": mode, "blends": []}
    state.report["blend"] = rep
    if mode == "none":
        return state
    n0, m0 = state.V.shape[0], state.F.shape[0]
    ncomp, lab0 = face_components(state.F, n0)
    sizes = np.bincount(lab0, minlength=ncomp)
    rep["components_before"] = int(ncomp)
    rep["components"] = [{"id": int(c), "faces": int(s)} for c, s in enumerate(sizes)]
    gap, note = max_gap_model_units(state, b)
    rep.update({"max_gap": gap, "max_gap_unit": note})
    opts = blend_options(cfg, gap)
    budget = b.get("time_budget_s")
    rep["time_budget_s"] = budget
    # the resource guard: minimizations stop at the stage's deadline, and no group is
    # started after it (auto)
    opts, deadline = with_deadline(opts, time.perf_counter(), budget)
    state.new_faces = np.zeros(m0, dtype=bool)
    state.new_face_groups = []
    if mode == "manual":
        placements = load_placement(b.placement_file)
        bad = [c for c in placements if not 0 <= c < ncomp]
        if bad:
            raise ConfigError(f"the blend placement names components {bad}; the mesh has 0..{ncomp - 1} "
                              "(see blend.components in report.json)")
        try:
            _attempt(state, rep, lab0, lab0, list(placements), opts, placements, out_dir, b)
        except DDEError as exc:
            raise type(exc)(f"the manual blend failed: {exc.message}", str(state.path)) from None
    else:
        _auto(state, rep, lab0, gap, opts, out_dir, b, deadline)
    rep["components_after"] = int(face_components(state.F, state.V.shape[0])[0])
    rep["new_vertices"] = int(state.V.shape[0] - n0)
    return state


def _auto(state: MeshState, rep: dict, lab0: np.ndarray, gap: float, opts, out_dir, b,
          deadline: float | None = None) -> None:
    """Blend the groups of close fragments, one at a time on the mesh as the previous ones
    left it: a whole group first; when it fails, each of its close pairs (nearest first),
    so that what can be joined is.  A component is known by its smallest face id (stable:
    blends only append faces), and a set of components that failed is not tried again."""
    from shapely.errors import ShapelyError

    failed: set = set()
    cache: dict = {}  # the fragments' own maps, kept between attempts (faces only ever appended)
    first = True
    while True:  # one round per successful blend (each joins two components or more)
        n, m = state.V.shape[0], state.F.shape[0]
        _, lab = face_components(state.F, n)
        key = np.full(int(lab.max()) + 1, m, dtype=np.int64)
        np.minimum.at(key, lab, np.arange(m))
        groups, close = fragment_groups(state.V, state.F, lab, gap, int(b.min_fragment_faces))
        if first:
            rep["close_pairs"] = [{"components": list(k), "border_distance": d} for k, d in sorted(close.items())]
            first = False
        cands = []
        for g in groups:  # a few groups
            cands.append(g)
            if len(g) > 2:
                cands += [list(k) for k, _ in sorted(close.items(), key=lambda kv: kv[1])
                          if k[0] in g and k[1] in g]
        done = False
        for comps in cands:  # in turn, until one blends
            ks = frozenset(int(key[c]) for c in comps)
            if ks in failed:
                continue
            if deadline is not None and time.perf_counter() > deadline:
                rep["time_budget_used_up"] = True
                rep["not_attempted"] = [list(map(int, c)) for c in cands[cands.index(comps):]]
                rep["not_attempted_reason"] = (f"not attempted: the blend stage's time budget "
                                               f"(blend.time_budget_s={b.get('time_budget_s')}) was used up")
                return
            try:
                _attempt(state, rep, lab, lab0, comps, opts, None, out_dir, b, cache)
                done = True
                break
            except DDEError:
                failed.add(ks)
            except (ValueError, ArithmeticError, np.linalg.LinAlgError, RuntimeError, ShapelyError) as exc:
                # auto is best effort: a geometry library's error on one group (shapely,
                # Triangle, a singular solve) leaves that group as it was, reported
                rep["blends"][-1]["reason"] = f"internal {type(exc).__name__}: {exc}"
                failed.add(ks)
        if not done:
            return


def _attempt(state: MeshState, rep: dict, lab: np.ndarray, lab0: np.ndarray, comps: list, opts, placements,
             out_dir, b, cache: dict | None = None) -> None:
    """One blend of the components ``comps`` (labels ``lab`` of the current faces), recorded
    in the report with the input's component ids (``lab0``); applied on success, the
    error re-raised after recording it on failure."""
    m = state.F.shape[0]
    m_in = lab0.size
    orig = [sorted(int(x) for x in np.unique(lab0[np.nonzero(lab[:m_in] == c)[0]])) for c in comps]
    gi = len(rep["blends"])
    rec = {"id": gi, "components": sorted(x for o in orig for x in o), "fragments": orig,
           "faces": [int(np.sum(lab == c)) for c in comps], "blended": False}
    rep["blends"].append(rec)
    try:
        res = blend_group(state.V, state.F, lab, comps, options=opts, placements=placements,
                          attributes=_attributes(state), cache=cache)
    except DDEError as exc:
        rec["reason"] = f"{type(exc).__name__}: {exc.message}"
        raise
    except Exception as exc:  # recorded, then handled by the caller (auto) or raised (manual)
        rec["reason"] = f"internal {type(exc).__name__}: {exc}"
        raise
    info = {k: v for k, v in res.info.items() if k != "attributes"}
    rec.update({"blended": True, **info, "target_area_uv": res.target_area,
                "optimizer": res.optimizer.summary(),
                "placements": [{"component": f.component, "parameterization": f.parameterization,
                                **f.placement.as_dict()} for f in res.fragments]})
    if out_dir is not None and bool(b.get("export_placement", True)):
        rec["placement_file"] = export_placement(out_dir, gi, res)
    _apply(state, res, m)


def _attributes(state: MeshState) -> np.ndarray | None:
    """Per-vertex values the new vertices get harmonically: colours, then the mean of each
    vertex's texture-coordinate corners."""
    parts = []
    if state.colors is not None:
        parts.append(state.colors[:, :3])
    if state.texture is not None:
        n = state.V.shape[0]
        f = state.F.reshape(-1)
        cnt = np.maximum(np.bincount(f, minlength=n), 1)
        uv = state.texture.uv.reshape(-1, 2)
        parts.append(np.c_[np.bincount(f, weights=uv[:, 0], minlength=n),
                           np.bincount(f, weights=uv[:, 1], minlength=n)] / cnt[:, None])
    return np.hstack(parts) if parts else None


def _apply(state: MeshState, res, m0: int) -> None:
    """Append one blend's vertices and faces (reversing the flipped fragments), check the
    result, and extend the new-face marks and the per-vertex attributes."""
    n0 = state.V.shape[0]
    F = state.F.copy()
    if res.flip_faces.size:
        F[res.flip_faces] = F[res.flip_faces][:, [0, 2, 1]]
    att = res.info.get("attributes")
    V = np.vstack([state.V, res.points])
    Fall = np.vstack([F, res.faces]).astype(np.int64)
    check_new_faces(V.shape[0], Fall, m0, "blending", state.path)
    touched = np.zeros(V.shape[0], dtype=bool)  # the vertices of the new faces
    touched[Fall[m0:].reshape(-1)] = True
    if state.texture is not None:
        tex = state.texture
        if res.flip_faces.size:
            tex.uv[res.flip_faces] = tex.uv[res.flip_faces][:, [0, 2, 1]]
        dcol = 3 if state.colors is not None else 0
        uvc = np.vstack([_attributes(state)[:, dcol:dcol + 2], att[:, dcol:dcol + 2]])[res.faces]
        vals, cnt = np.unique(tex.material, return_counts=True)
        mat = np.full(res.faces.shape[0], int(vals[np.argmax(cnt)]) if vals.size else -1, dtype=np.int64)
        state.texture = tex.append(uvc, mat)
    if state.colors is not None:
        state.colors = np.vstack([state.colors, np.clip(att[:, :3], 0.0, 1.0)])
    if state.normals is not None:
        Nv = vertex_normals(V, Fall)
        N = np.vstack([state.normals, Nv[n0:]])
        N[touched] = Nv[touched]
        state.normals = N
    state.V, state.F = V, Fall
    old = state.new_faces if state.new_faces is not None and state.new_faces.size == m0 else np.zeros(m0, bool)
    state.new_faces = np.r_[old, np.ones(res.faces.shape[0], dtype=bool)]
    state.new_face_groups = list(state.new_face_groups or []) + [m0 + np.arange(res.faces.shape[0])]
    state.blends = list(state.blends or []) + [res]
