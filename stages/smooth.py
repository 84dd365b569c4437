"""Stage *smooth*: DDE as a low-pass filter on selected zones (Lévy 2003, §1.2, Figure 2).

Runs after *extrapolate*, before *metrics*.  ``smooth=none`` (the default) does nothing;
``smooth=region`` frees the vertices of a region (``region``):

* ``all``: every vertex;
* ``indices``: the vertex ids in ``indices_file`` (ids of the input file as read; text
  with whitespace- or comma-separated integers, a JSON list, or ``.npy``), mapped
  through cleanup;
* ``sphere``: within ``radius_rel_diag`` (relative to the bounding-box diagonal) of
  ``centre`` (model units);
* ``box``: inside ``box_min`` .. ``box_max`` (model units);
* ``rings``: within ``rings`` rings (a count of edges) of ``vertices`` (ids as above);
* ``noise``: vertices farther than ``k_sigma`` times the robust noise level from the
  least-squares plane of their ``noise_rings`` ring (:func:`dde.smooth.noise_region`),
  grown by ``noise_dilate`` rings.

Then ``falloff_rings`` rings around the region are freed too with a growing
attachment, so the zone blends in; every other vertex stays exactly where it is.
The free vertices are covered by patches: the faces that touch them plus
``support_rings`` fixed rings, one patch per connected piece when it is a disc with
holes; a piece that is not (a closed surface, a handle) or has more than
``max_patch_faces`` faces is split in two along its principal axis, recursively
(``patching: split``), or the zone is cut by the automatic atlas into disc charts of
about ``atlas_chart_faces`` faces (``patching: atlas``, :mod:`dde.atlas`); the
patches are solved in turn ``sweeps`` times (block Gauss-Seidel: each sees its
neighbours' current positions), so the zone shows no seam where patches meet.  Each
patch is parameterized by the input's own texture coordinates when it has them
without a seam (``parameterization: auto``), else by LSCM of the input, recomputed
``reparameterize`` times on the smoothed result (LSCM of a noisy patch carries the
noise; the texture's own coordinates are never changed).  With ``patching: joint``,
``parameterization: unfold`` builds no atlas: every edge's §2.3 energy is taken on the
isometric unfolding of its own two triangles (of the input, then of the smoothed zone
when re-parameterized), so no seam layout can change the result.

Connectivity, colours and texture coordinates are untouched.  The report has, for the
zone: the conformal distortion of the result with respect to the kept
parameterization (and of the input), the texture stretch (per-face change of the
singular values of the map from uv to 3D), the Hausdorff and RMS distances to the
input, the volume and area changes, the MES energy before and after, and times.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from dde.errors import ConfigError, DDEError, InputError
from dde.metrics import conformal_distortion, summarize
from dde.parameterize import lscm
from dde.smooth import (SmoothOptions, area_change, box_region, free_and_weights, noise_region,
                        ring_distance, signed_volume, smooth_patch, smoothed_normals, sphere_region,
                        texture_stretch)
from dde.topology import face_components
from .charts import extract_chart
from .dde import optimizer_options, with_deadline
from .state import MeshState

REGIONS = ("all", "indices", "sphere", "box", "rings", "noise")


def smooth_options(cfg) -> SmoothOptions:
    s, o = cfg.smooth, cfg.optimize
    return SmoothOptions(
        attachment=float(s.attachment), falloff_rings=int(s.falloff_rings), normal_rings=int(s.normal_rings),
        guard_min_angle_deg=float(s.guard_min_angle_deg), guard_rounds=int(s.guard_rounds),
        guard_crossings=bool(s.get("guard_crossings", True)),
        # smoothing has its own dof and SQP warm start
        **{**optimizer_options(o), "dof": str(s.dof),
           "warm_start_sqp_iterations": int(s.warm_start_sqp_iterations)})


def load_indices(path, n_input: int) -> np.ndarray:
    p = Path(str(path))
    if not p.is_file():
        raise InputError("vertex index file not found", str(p))
    try:
        if p.suffix.lower() == ".npy":
            ids = np.load(p, allow_pickle=False)
        elif p.suffix.lower() == ".json":
            ids = np.asarray(json.loads(p.read_text(encoding="utf-8")))
        else:
            ids = np.asarray(p.read_text(encoding="utf-8").replace(",", " ").split(), dtype=np.float64)
        ids = np.asarray(ids).reshape(-1)
        if ids.size and not np.all(ids == np.round(ids)):
            raise ValueError("non-integer ids")
        ids = ids.astype(np.int64)
    except (ValueError, TypeError, OSError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read vertex ids: {exc}", str(p)) from None
    bad = (ids < 0) | (ids >= n_input)
    if bad.any():
        raise InputError(f"{int(bad.sum())} vertex ids are outside 0..{n_input - 1} (first: {int(ids[bad][0])})",
                         str(p))
    return ids


def _input_ids(state: MeshState, ids: np.ndarray, what: str) -> np.ndarray:
    """Input-file vertex ids -> current ids (through cleanup's map); dropped ones are refused."""
    vmap = state.input_vertex_map
    if vmap is None:
        return ids
    out = vmap[ids]
    if np.any(out < 0):
        raise ConfigError(f"smooth.{what}: {int(np.sum(out < 0))} of the listed vertices were removed by cleanup")
    return out


def select_region(state: MeshState, s) -> tuple[np.ndarray, dict]:
    """The core region ``(n,)`` mask and what selected it."""
    V, F = state.V, state.F
    n = V.shape[0]
    kind = str(s.region)
    info: dict = {"region": kind}
    if kind not in REGIONS:
        raise ConfigError(f"smooth.region must be one of {REGIONS}, got {kind!r}")
    if kind == "all":
        mask = np.ones(n, dtype=bool)
    elif kind == "indices":
        if s.get("indices_file") in (None, "???"):
            raise ConfigError("smooth.region=indices needs smooth.indices_file")
        n_in = state.report.get("input", {}).get("vertices", n)
        ids = _input_ids(state, load_indices(s.indices_file, int(n_in)), "indices_file")
        mask = np.zeros(n, dtype=bool)
        mask[ids] = True
    elif kind == "sphere":
        if s.get("centre") is None:
            raise ConfigError("smooth.region=sphere needs smooth.centre=[x,y,z] (model units)")
        r = float(s.radius_rel_diag) * state.diag
        mask = sphere_region(V, list(s.centre), r)
        info["radius"] = r
    elif kind == "box":
        if s.get("box_min") is None or s.get("box_max") is None:
            raise ConfigError("smooth.region=box needs smooth.box_min and smooth.box_max (model units)")
        mask = box_region(V, list(s.box_min), list(s.box_max))
    elif kind == "rings":
        if not s.get("vertices"):
            raise ConfigError("smooth.region=rings needs smooth.vertices=[ids]")
        ids = _input_ids(state, np.asarray(list(s.vertices), dtype=np.int64), "vertices")
        seed = np.zeros(n, dtype=bool)
        seed[ids] = True
        mask = ring_distance(F, n, seed, int(s.rings)) >= 0
    else:
        mask, sigma = noise_region(V, F, float(s.k_sigma), int(s.noise_rings))
        if int(s.noise_dilate) > 0 and mask.any():
            mask = ring_distance(F, n, mask, int(s.noise_dilate)) >= 0
        info.update({"noise_sigma": sigma, "noise_sigma_rel_diag": sigma / max(state.diag, 1e-300)})
    info["vertices"] = int(mask.sum())
    return mask, info


def _split(state: MeshState, faces: np.ndarray, max_faces: int, depth: int = 0) -> list:
    """Face sets (global ids) of patches that are discs with holes, splitting ``faces`` in
    two along the principal axis of their centroids while they are not (or too big)."""
    if faces.size <= max_faces:
        got, _ = extract_chart(state, np.unique(faces), [])
        if got is not None and got[4]:  # a disc with holes, not closed
            return [faces]
    if faces.size < 8 or depth > 24:
        return []
    c = state.V[state.F[faces]].mean(axis=1)
    _, _, Wt = np.linalg.svd(c - c.mean(axis=0), full_matrices=False)
    t = (c - c.mean(axis=0)) @ Wt[0]
    half = t <= np.median(t)
    out = []
    for part in (faces[half], faces[~half]):  # two halves, each maybe in several pieces
        if part.size == 0:
            continue
        sub = state.F[part]
        nc, lab = face_components(sub, state.V.shape[0])
        for k in range(nc):  # a few pieces
            out += _split(state, part[lab == k], max_faces, depth + 1)
    return out


def _patches(state: MeshState, free: np.ndarray, support: int, max_faces: int, how: str = "split",
             atlas_faces: int = 20000) -> list:
    """(core faces, patch faces) pairs: core = faces with a free vertex; patch = core plus
    ``support`` rings.  ``how="atlas"`` takes the cores from the automatic atlas of the
    zone (:func:`dde.atlas.build_atlas`, charts of about ``atlas_faces`` faces)."""
    from dde.topology import ring_faces
    F = state.F
    core = free[F].any(axis=1)
    cidx = np.nonzero(core)[0]
    if cidx.size == 0:
        return []
    if how == "atlas":
        from dde.atlas import build_atlas
        at = build_atlas(state.V, F[cidx], target_chart_faces=atlas_faces)
        out = []
        for ch in at.charts:  # one iteration per chart of the zone
            p = cidx[ch.faces]
            g = ring_faces(F, state.V.shape[0], np.unique(F[p]), support) | core_mask(F.shape[0], p)
            sub = _split(state, np.nonzero(g)[0], max_faces)
            out.append((p, sub[0] if len(sub) == 1 else p))
        return out
    if how != "split":
        raise ConfigError(f"smooth.patching must be split or atlas, got {how!r}")
    nc, lab = face_components(F[cidx], state.V.shape[0])
    out = []
    for k in range(nc):  # one iteration per connected piece of the zone
        piece = cidx[lab == k]
        grown = ring_faces(F, state.V.shape[0], np.unique(F[piece]), support) | core_mask(F.shape[0], piece)
        gidx = np.nonzero(grown)[0]
        parts = _split(state, gidx, max_faces)
        if len(parts) == 1:
            out.append((piece, parts[0]))
            continue
        for p in _split(state, piece, max_faces):  # split the core, then grow each part
            g = ring_faces(F, state.V.shape[0], np.unique(F[p]), support) | core_mask(F.shape[0], p)
            sub = _split(state, np.nonzero(g)[0], max_faces)
            if len(sub) == 1:
                out.append((p, sub[0]))
            else:  # the support ring itself is not a disc: the core part alone
                out.append((p, p))
    return out


def core_mask(m: int, idx: np.ndarray) -> np.ndarray:
    mask = np.zeros(m, dtype=bool)
    mask[idx] = True
    return mask


def run(state: MeshState, cfg) -> MeshState:
    s = cfg.get("smooth")
    mode = "none" if s is None else str(s.mode)
    if mode == "none":
        return state
    if mode != "region":
        raise ConfigError(f"smooth.mode must be none or region, got {mode!r}")
    t0 = time.perf_counter()
    opts = smooth_options(cfg)
    budget = s.get("time_budget_s")
    opts, _ = with_deadline(opts, t0, budget)  # the resource guard: every minimization stops there
    V0 = state.V.copy()
    F = state.F
    n = V0.shape[0]
    core, info = select_region(state, s)
    h = state.mean_edge_length
    free, w = free_and_weights(F, n, core, np.zeros(n, dtype=bool), opts.attachment / max(h, 1e-300) ** 2,
                               opts.falloff_rings)
    D = smoothed_normals(V0, F, opts.normal_rings)
    patching = str(s.get("patching", "joint"))
    if patching == "joint":
        return _run_joint(state, s, opts, V0, free, w, D, info, t0)
    patches = _patches(state, free, int(s.support_rings), int(s.max_patch_faces),
                       patching, int(s.get("atlas_chart_faces", 20000)))
    X = V0.copy()
    rep: dict = {"mode": mode, **info, "free_vertices": int(free.sum()),
                 "attachment": opts.attachment, "falloff_rings": opts.falloff_rings, "time_budget_s": budget}
    out_of_time = False
    sweeps = int(s.sweeps) if len(patches) > 1 else 1
    e_before = e_after = 0.0
    dist_in, dist_out = [], []
    iters, kinds, failed, collapsed, guarded, crossing = 0, [], [], 0, 0, 0
    sweep = 0
    while sweep < sweeps:  # block Gauss-Seidel over the patches
        pi = 0
        while pi < len(patches):  # one iteration per patch (a patch LSCM folds is split in two)
            core_f, pf = patches[pi]
            pi += 1
            if opts.convergence.deadline is not None and time.perf_counter() > opts.convergence.deadline:
                failed.append(f"patch {pi - 1}: not attempted: the smooth stage's time budget "
                              f"(smooth.time_budget_s={budget}) was used up")
                out_of_time = True
                continue
            got, why = extract_chart(state, np.unique(pf), [])
            if got is None:
                failed.append(f"patch {pi - 1}: {why}")
                continue
            faces, verts, Fl, _, _ = got
            pfree = free[verts] & core_mask(n, np.unique(F[core_f]))[verts]
            Xl = X[verts]
            try:
                UV, how = _patch_uv(state, faces, Fl, verts, Xl, str(s.parameterization))
            except DDEError as exc:
                halves = _split(state, core_f, max(core_f.size // 2, 8)) if core_f.size >= 16 else []
                if len(halves) < 2:
                    failed.append(f"patch {pi - 1}: {type(exc).__name__}: {exc.message}")
                    continue
                from dde.topology import ring_faces
                new = []
                for hcore in halves:  # each half with its own support rings
                    g = ring_faces(F, n, np.unique(F[hcore]), int(s.support_rings)) | core_mask(F.shape[0], hcore)
                    sub = _split(state, np.nonzero(g)[0], int(s.max_patch_faces))
                    new.append((hcore, sub[0] if len(sub) == 1 else hcore))
                patches[pi - 1:pi] = new
                pi -= 1
                sweeps = max(sweeps, int(s.sweeps))
                continue
            try:
                reps = int(s.reparameterize) if how.startswith("lscm") else 0
                obst = _obstacles(X, F, core_mask(F.shape[0], faces)) if opts.guard_crossings else None
                for rnd in range(1 + reps):  # LSCM refreshed on the smoothed patch
                    r = smooth_patch(Xl, Fl, UV, pfree, w[verts], opts, directions=D[verts], obstacles=obst)
                    out_of_time |= r.optimizer is not None and r.optimizer.stop_reason == "time_budget"
                    if rnd < reps:
                        try:
                            UV = lscm(r.X, Fl)
                        except DDEError:  # keep the last one
                            break
                Xn = r.X
            except DDEError as exc:
                failed.append(f"patch {pi}: {type(exc).__name__}: {exc.message}")
                continue
            # pinched copies of one vertex: the patch moves every copy alike (same direction, same data)
            X[verts[pfree]] = Xn[pfree]
            if sweep == sweeps - 1:
                e_before += r.energy_before
                e_after += r.energy_after
                if r.optimizer is not None:
                    iters += r.optimizer.iterations
                collapsed += r.collapsed_faces
                crossing += r.crossing_pairs
                guarded += r.guard_rounds
                dist_in.append(conformal_distortion(V0[verts], UV, Fl))
                dist_out.append(conformal_distortion(X[verts], UV, Fl))
                kinds.append(how)
        sweep += 1
    cat = lambda xs: np.concatenate(xs) if xs else np.zeros(0)
    rep.update({
        "patches": len(patches), "sweeps": sweeps,
        "parameterization": sorted(set(kinds)), "patch_failures": failed, "optimizer_iterations": iters,
        "guard_rounds": guarded, "collapsed_faces": collapsed, "crossing_pairs": crossing,
        "time_budget_used_up": out_of_time,
        "conformal_distortion_input": summarize(cat(dist_in)),
        "conformal_distortion_output": summarize(cat(dist_out)),
        "mes_energy": {"before": e_before, "after": e_after},
    })
    _finish(state, rep, V0, X, t0)
    return state


def _zone_uv(state: MeshState, faces: np.ndarray, Fz: np.ndarray, Xz: np.ndarray, atlas, choice: str):
    """Per-corner uv ``(m_z, 3, 2)`` of the zone's faces in their atlas chart and the
    chart labels: the texture's coordinates for a chart that has them without a seam
    (``auto``/``texture``), else the chart's LSCM; a chart without a valid map has each
    of its faces as its own chart (every edge there is unfolded locally)."""
    from dde.parameterize import signed_areas
    m = Fz.shape[0]
    labels = atlas.labels.copy()
    cuv = np.zeros((m, 3, 2))
    kinds = []
    nxt = labels.max() + 1 if m else 0
    for ch in atlas.charts:  # one iteration per chart
        used = None
        if choice != "lscm" and state.texture is not None:
            from .texture import vertex_uv
            tuv = state.texture.uv[faces[ch.faces]]
            U, seam = vertex_uv(ch.F, tuv, ch.vertices.size)
            A = signed_areas(U, ch.F)
            if not seam.any() and (np.all(A > 0) or np.all(A < 0)):
                used = (U if A[0] > 0 else U * np.array([1.0, -1.0]))[ch.F]
                kinds.append("texture")
        if used is None and ch.UV is not None:
            used = ch.UV[ch.F]
            kinds.append(ch.method or "lscm")
        if used is None:  # no map: every face of the chart on its own
            labels[ch.faces] = nxt + np.arange(ch.faces.size)
            nxt += ch.faces.size
            kinds.append("unfolded")
            continue
        cuv[ch.faces] = used
    return cuv, labels, kinds


def _obstacles(X: np.ndarray, F: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """The triangles ``(k, 3, 3)`` at ``X`` of the faces outside the mask ``inside`` whose
    boxes overlap the inside faces' box grown by a tenth of its diagonal on every side
    (what the moved faces of a smoothing can reach), for the crossing guard."""
    from dde.geometry import _boxes

    lo, hi = _boxes(X, F)
    blo, bhi = lo[inside].min(axis=0), hi[inside].max(axis=0)
    pad = 0.1 * float(np.linalg.norm(bhi - blo))
    near = ~inside & np.all(hi >= blo - pad, axis=1) & np.all(lo <= bhi + pad, axis=1)
    return X[F[near]]


def _run_joint(state: MeshState, s, opts, V0, free, w, D, info, t0) -> MeshState:
    """Smooth the whole zone in one solve: the zone (faces touching a free vertex plus
    ``support_rings`` fixed rings) is cut by the automatic atlas, and the MES energy is
    continuous across the charts' seams (:func:`dde.atlas.atlas_energy`), so the result
    does not depend on where the seams are."""
    from dde.atlas import atlas_energy, build_atlas
    from dde.topology import ring_faces
    F = state.F
    n = V0.shape[0]
    core = free[F].any(axis=1)
    budget = s.get("time_budget_s")
    rep: dict = {"mode": "region", **info, "free_vertices": int(free.sum()), "patching": "joint",
                 "attachment": opts.attachment, "falloff_rings": opts.falloff_rings, "time_budget_s": budget,
                 "time_budget_used_up": False}
    X = V0.copy()
    if core.any():
        zone = ring_faces(F, n, np.unique(F[core]), int(s.support_rings)) | core
        faces = np.nonzero(zone)[0]
        used, inv = np.unique(F[faces].reshape(-1), return_inverse=True)
        Fz = inv.reshape(-1, 3)
        Xz = V0[used]
        choice = str(s.parameterization)
        if choice not in ("auto", "lscm", "texture", "unfold"):
            raise ConfigError(f"smooth.parameterization must be auto, lscm, texture or unfold, got {choice!r}")
        if choice == "unfold":  # no charts: every edge on the unfolding of its two triangles
            from dde.geometry import flatten_triangles
            at, labels, kinds = None, np.arange(Fz.shape[0]), ["unfolded"]
            cuv = flatten_triangles(Xz, Fz)
        else:
            at = build_atlas(Xz, Fz, target_chart_faces=int(s.get("atlas_chart_faces", 20000)))
            cuv, labels, kinds = _zone_uv(state, faces, Fz, Xz, at, choice)
        fz = free[used]
        cuv_input = cuv.copy()  # the input's parameterization: the metrics are against it
        reps = int(s.reparameterize) if "texture" not in kinds else 0
        Xp = Xz  # the positions the parameterization (and the seams' unfolding) comes from
        obst = _obstacles(V0, F, zone) if opts.guard_crossings else None  # the fixed faces around the zone
        for rnd in range(1 + reps):  # the parameterization refreshed on the smoothed zone
            en, nseam = atlas_energy(Xp, Fz, labels, cuv, weighting=opts.weighting, free=fz)
            r = smooth_patch(Xz, Fz, None, fz, w[used], opts, directions=D[used], energy=en, obstacles=obst)
            if r.optimizer is not None and r.optimizer.stop_reason == "time_budget":
                rep["time_budget_used_up"] = True
                break  # the budget is used up: keep this round's result
            if rnd < reps:
                Xp = r.X
                from dde.parameterize import lscm
                for ch in (at.charts if at is not None else ()):  # one iteration per chart: its LSCM on the smoothed positions
                    if ch.UV is None or kinds and ch.method == "slim":
                        continue
                    try:
                        cuv[ch.faces] = lscm(r.X[ch.vertices], ch.F)[ch.F]
                    except DDEError:
                        pass
        X[used[fz]] = r.X[fz]
        from dde.metrics import conformal_distortion
        zuv = cuv_input.reshape(-1, 2)
        Fc = np.arange(3 * Fz.shape[0]).reshape(-1, 3)
        d_in = conformal_distortion(V0[used][Fz].reshape(-1, 3), zuv, Fc)
        d_out = conformal_distortion(X[used][Fz].reshape(-1, 3), zuv, Fc)
        rep.update({"charts": len(at.charts) if at is not None else 0, "seam_edges": nseam,
                    "atlas_seconds": at.seconds if at is not None else 0.0,
                    "parameterization": sorted(set(kinds)),
                    "optimizer_iterations": r.optimizer.iterations if r.optimizer else 0,
                    "optimizer": r.optimizer.summary() if r.optimizer else None,
                    "guard_rounds": r.guard_rounds, "collapsed_faces": r.collapsed_faces,
                    "crossing_pairs": r.crossing_pairs,
                    "conformal_distortion_input": summarize(d_in[np.isfinite(d_in)]),
                    "conformal_distortion_output": summarize(d_out[np.isfinite(d_out)]),
                    "mes_energy": {"before": r.energy_before, "after": r.energy_after}})
    _finish(state, rep, V0, X, t0)
    return state


def _finish(state: MeshState, rep: dict, V0: np.ndarray, X: np.ndarray, t0: float) -> None:
    """The zone's metrics, the new positions and normals."""
    F = state.F
    n = V0.shape[0]
    moved = np.any(X != V0, axis=1)
    mf = moved[F].any(axis=1)
    if state.texture is not None and mf.any():
        st = texture_stretch(V0, X, None, F[mf], corner_uv=state.texture.uv[mf])
        rep["texture_degenerate_faces"] = int(np.sum(np.isnan(st)))
        st = st[np.isfinite(st)]
        rep["texture_stretch"] = summarize(st) if st.size else None
    else:
        rep["texture_stretch"] = None
    hd = _surface_distances(V0, X, F) if moved.any() else {"rms": 0.0, "hausdorff": 0.0}
    diag = max(state.diag, 1e-300)
    rep.update({"moved_vertices": int(moved.sum()),
                "distance_to_input": {**hd, "rms_rel_diag": hd["rms"] / diag,
                                      "hausdorff_rel_diag": hd["hausdorff"] / diag},
                "volume_change_rel": _rel(signed_volume(X, F), signed_volume(V0, F)),
                "area_change_rel": area_change(V0, X, F), "seconds": time.perf_counter() - t0})
    state.V = X
    state.moved_faces = mf
    if state.normals is not None and moved.any():
        from dde.geometry import vertex_normals
        Nv = vertex_normals(X, F)
        touched = core_mask(n, np.unique(F[mf]))
        state.normals = np.where(touched[:, None], Nv, state.normals)
    state.report["smoothing"] = rep


def _rel(a: float, b: float) -> float:
    return float(a / b - 1.0) if b != 0 else 0.0


def _patch_uv(state: MeshState, faces: np.ndarray, Fl: np.ndarray, verts: np.ndarray, Xl: np.ndarray,
              choice: str) -> tuple[np.ndarray, str]:
    """The patch's parameterization: the input's texture coordinates (``texture``, or
    ``auto`` when the patch has them without a seam), else LSCM of the input."""
    if choice not in ("auto", "lscm", "texture"):
        raise ConfigError(f"smooth.parameterization must be auto, lscm or texture with patching "
                          f"split or atlas (unfold needs patching=joint), got {choice!r}")
    if choice != "lscm" and state.texture is not None:
        from dde.parameterize import signed_areas
        from .texture import vertex_uv
        U, seam = vertex_uv(Fl, state.texture.uv[faces], verts.size)
        A = signed_areas(U, Fl)
        if not seam.any() and (np.all(A > 0) or np.all(A < 0)):
            return (U if A[0] > 0 else U * np.array([1.0, -1.0])), "texture"
        if choice == "texture":
            raise ConfigError("smooth.parameterization=texture: the zone crosses a texture seam or the "
                              "texture folds there (use auto or lscm)")
    try:
        return lscm(Xl, Fl), "lscm"
    except DDEError:
        # LSCM of a noisy patch can fold a skinny face: parameterize a lightly smoothed copy
        from dde.smooth import adjacency
        A = adjacency(Fl, Xl.shape[0])
        deg = np.asarray(A.sum(axis=1)).ravel()
        Xs = Xl.copy()
        for _ in range(3):  # three umbrella passes
            Xs = 0.5 * Xs + 0.5 * (A @ Xs) / np.maximum(deg, 1)[:, None]
        return lscm(Xs, Fl), "lscm_presmoothed"


def _surface_distances(V0: np.ndarray, V1: np.ndarray, F: np.ndarray) -> dict:
    """RMS and Hausdorff distances between the input and output surfaces (the metrics
    stage's :func:`~stages.metrics.distances_to_input`)."""
    from .metrics import distances_to_input
    d = distances_to_input(V0, F, V1, F)
    return {"rms": d["rms"], "hausdorff": d["hausdorff"]}
