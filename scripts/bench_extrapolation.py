#!/usr/bin/env python3
"""Border extrapolation against ground truth: crop a band off a scan's border, extend it back.

    python scripts/bench_extrapolation.py [--meshes NAME ...] [--width W] [--samples N]
                                          [--seed S] [--peers NAME ...] [--timeout S] [--out DIR]

Protocol (the issue's crop-and-recover test of ``extrapolate=offset``):

1. **Crop.**  Every face with a vertex closer than ``width`` × the bounding-box
   diagonal ``D`` of the scan to its open border (the scan's longest boundary loop;
   Dijkstra distance along the edges, the removal rule of ``accuracy_cases.cut_disc``)
   is removed; of what is left the largest edge-connected component is kept (faces of
   the other components are removed too, counted as ``islands``).  The cropped mesh
   must have the same number of boundary loops as the scan, the new border being one
   loop with no repeated vertex and no pinched vertex; otherwise the mesh is reported
   as "crop rejected" and not extended.  The removed faces (on the scan's own
   vertices) are the ground truth, "the band".
2. **Extend.**  The cropped mesh goes through the in-memory pipeline
   (``stages.pipeline.repair_arrays``, default config plus ``extrapolate=offset`` and
   ``extrapolate.borders=[<id of the new border>]``).  The 3D distance must be
   ``width × D`` of the *original* scan, while ``distance_rel_diag`` is relative to the
   cropped mesh's diagonal ``D'``: the script passes ``width × D / D'`` and checks the
   distance the stage reports.  The loop id is found by running the cleanup stage
   first and matching the loop's vertices (cleanup may renumber them).
3. **Measure.**  ``--samples`` points (default 20,000) are drawn on the band,
   area-weighted, with a fixed seed; for each, the distance to the output surface
   (old and new faces; Open3D's closest-point query, ``accuracy_metrics._closest_on``).
   Reported: the share of samples within 0.25 % and within 1 % of ``D``, the mean and
   maximum distance, and the same per bin of distance from the cropped border (Dijkstra
   distance on the scan's edge graph from the new border's vertices, interpolated
   linearly in each band triangle): five bins of ``width / 5`` and an overflow bin (the
   band's outer faces reach one edge past ``width``, and Dijkstra overestimates the
   geodesic distance).  Also: the time of the extrapolate stage, the new vertices,
   ``border_moved`` (distance of the new border to the old one, from the stage's report)
   and the self-intersections involving new faces (``report["metrics"]``).
4. **References.**  ``crop only`` measures the cropped mesh itself (nothing added): the
   share of the band that is "recovered" for free, next to the border.  The peers
   (``scripts/peers.py``; default ``libigl_biharmonic`` and ``cgal_c1``, skipped with a
   note when not installed) cannot extrapolate: pointed at the border they cap it, and
   the cap is measured with the same metric.

Targets (per mesh, DDE): at least 90 % of the band's samples within 1 % of ``D`` and
60 % within 0.25 %.  Nothing here is tuned to DDE: a failed or unextended border is
recorded with its reason and counts as a missed target.  Timings are wall-clock of one
run on a shared machine: reported, never asserted.

Writes ``<out>/extrapolation.md`` and ``<out>/extrapolation.json``.  Exits with code 2
when the shared data folder (``DDE_SHARED_DATA`` or ``../shared/data``) is missing.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import traceback
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "tests"))
from stages.io import json_default  # noqa: E402

SHARED = Path(os.environ.get("DDE_SHARED_DATA", ROOT.parent / "shared" / "data"))  # as tests/conftest.py

# short name -> file in the shared data folder (both are discs: one boundary loop)
MESHES = {"face_scan": "face_scan.off", "demosthenes": "demosthenes_bust.obj"}
DEFAULT_PEERS = ("libigl_biharmonic", "cgal_c1")
TOL_FINE, TOL_COARSE = 0.0025, 0.01          # fractions of the original diagonal
TARGET_FINE, TARGET_COARSE = 0.60, 0.90      # shares of the band's samples
N_BINS = 5
# the issue's figures for a removed 5 % band of face_scan.off (reference, not measured here)
ISSUE_REFERENCE = {("face_scan", "libigl_biharmonic"): (0.355, 0.726),
                   ("face_scan", "cgal_c1"): (0.255, 0.563)}


# ---------------------------------------------------------------------------- helpers
def _diag(V) -> float:
    return float(np.linalg.norm(V.max(0) - V.min(0))) if len(V) else 0.0


def _areas(V, F):
    q = V[F]
    return 0.5 * np.linalg.norm(np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]), axis=1)


def _edge_graph(V, F):
    import bench_optimizers as bo
    return bo._edge_graph(V, F)


def _compact(V, F):
    used, inv = np.unique(F.reshape(-1), return_inverse=True)
    return V[used], inv.reshape(-1, 3), used


def load_mesh(name: str):
    """``(V, F, label)`` of a short name of :data:`MESHES`, a file of the shared folder or
    a path; unreferenced vertices dropped; must be oriented and edge-manifold."""
    from dde.topology import edge_face_counts
    from stages.io import read_mesh

    if name in MESHES:
        p = SHARED / MESHES[name]
    elif (SHARED / name).exists():
        p = SHARED / name
    else:
        p = Path(name)
    label = next((k for k, v in MESHES.items() if (SHARED / v) == p), p.stem)
    V, F, _, _ = read_mesh(p)
    V, F, _ = _compact(np.asarray(V, np.float64), np.asarray(F, np.int64))
    ec = edge_face_counts(F)
    if ec["non_manifold_edges"] or ec["misoriented_edges"]:
        raise ValueError(f"{p}: not an oriented edge-manifold mesh ({ec})")
    return V, F, label, p


def crop_border(V, F, width_rel: float) -> dict:
    """Step 1: remove the band of ``width_rel`` × diagonal along the longest boundary loop.

    Returns a dict with the cropped mesh (``V2``, ``F2``, ``kept``: ``V2 == V[kept]``),
    its new border ``loop`` (in ``V2``'s numbering), the band's faces ``gt_F`` (on ``V``)
    and the figures of the crop; ``error`` is set when the crop is rejected."""
    from scipy.sparse.csgraph import dijkstra
    from dde.topology import boundary_loops, count_pinched_vertices, face_components

    n = V.shape[0]
    diag = _diag(V)
    loops = boundary_loops(F, n)
    out: dict = {"diag": diag, "vertices": int(n), "faces": int(F.shape[0]),
                 "loops": [int(L.vertices.size) for L in loops], "error": None}
    if not loops:
        out["error"] = "the scan has no boundary loop"
        return out
    per = [float(np.linalg.norm(V[L.vertices] - V[np.roll(L.vertices, -1)], axis=1).sum()) for L in loops]
    border = loops[int(np.argmax(per))].vertices
    out.update({"border_edges": int(border.size), "border_perimeter_rel_diag": max(per) / diag})
    G = _edge_graph(V, F)
    d = dijkstra(G, indices=border, min_only=True)
    keep = ~(d < width_rel * diag)[F].any(axis=1)
    out["band_faces_rule"] = int((~keep).sum())
    nck, lab = face_components(F[keep], n)
    islands = 0
    if nck > 1:
        idx = np.nonzero(keep)[0]
        big = np.argmax(np.bincount(lab))
        islands = int(nck - 1)
        out["island_faces"] = int((lab != big).sum())
        keep[idx[lab != big]] = False
    out["islands"] = islands
    if not keep.any():
        out["error"] = "the crop removed every face"
        return out
    V2, F2, kept = _compact(V, F[keep])
    loops2 = boundary_loops(F2, V2.shape[0])
    before = {tuple(np.sort(L.vertices)) for L in loops}
    new = [L for L in loops2 if tuple(np.sort(kept[L.vertices])) not in before]
    out.update({"cropped_vertices": int(V2.shape[0]), "cropped_faces": int(F2.shape[0]),
                "cropped_diag": _diag(V2), "cropped_loops": [int(L.vertices.size) for L in loops2],
                "removed_faces": int((~keep).sum()), "band_area_rel_diag2": float(_areas(V, F[~keep]).sum()) / diag**2})
    pinched = count_pinched_vertices(F2, V2.shape[0])
    if len(new) != 1 or len(loops2) != len(loops):
        out["error"] = (f"crop rejected: {len(new)} new boundary loops ({len(loops2)} loops in all, "
                        f"{len(loops)} before); the new border is not a single loop")
    elif np.unique(new[0].vertices).size != new[0].vertices.size or pinched:
        out["error"] = f"crop rejected: the new border is not simple ({pinched} pinched vertices)"
    if out["error"] is None:
        loop = new[0].vertices
        out.update({"V2": V2, "F2": F2, "kept": kept, "loop": loop, "new_border_edges": int(loop.size),
                    "new_border_perimeter_rel_diag":
                        float(np.linalg.norm(V2[loop] - V2[np.roll(loop, -1)], axis=1).sum()) / diag})
    out["gt_F"] = F[~keep]
    out["graph"] = G
    return out


def band_samples(V, gt_F, n: int, seed: int):
    """``n`` area-weighted uniform samples on the band: points, triangle, barycentrics."""
    rng = np.random.default_rng(seed)
    a = _areas(V, gt_F)
    tri = rng.choice(gt_F.shape[0], size=n, p=a / a.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    B = np.c_[1.0 - s, s * (1.0 - r2), s * r2]
    q = V[gt_F[tri]]
    P = np.einsum("ij,ijk->ik", B, q)
    return P, tri, B


def measure_band(P, dist_from_border, V_out, F_out, diag, width_rel) -> dict:
    """Distances from the band's samples to the output surface, overall and per bin of
    distance from the cropped border; every distance as a fraction of ``diag``."""
    from accuracy_metrics import _closest_on

    d, _ = _closest_on(np.asarray(V_out, np.float64), np.asarray(F_out, np.int64))(P)
    e = d / diag
    rec = {"within_0.25pct": float(np.mean(e <= TOL_FINE)), "within_1pct": float(np.mean(e <= TOL_COARSE)),
           "mean": float(e.mean()), "max": float(e.max()), "p95": float(np.percentile(e, 95)), "bins": []}
    g = dist_from_border / diag
    edges = [width_rel * k / N_BINS for k in range(N_BINS + 1)] + [np.inf]
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (g >= lo) & (g < hi)
        rec["bins"].append({"lo": lo, "hi": None if np.isinf(hi) else hi, "samples": int(m.sum()),
                            "mean": float(e[m].mean()) if m.any() else None,
                            "max": float(e[m].max()) if m.any() else None,
                            "within_1pct": float(np.mean(e[m] <= TOL_COARSE)) if m.any() else None})
    return rec


# ---------------------------------------------------------------------------- methods
def _compose(overrides):
    from conftest import compose
    return compose(["input=bench_extrapolation"] + list(overrides))


def _loop_id_after_cleanup(V2, F2, loop, cfg):
    """The id that the holes stage will give ``loop``: run cleanup as the pipeline does,
    match the loop's vertices by coordinates, trace the loops."""
    from scipy.spatial import cKDTree
    from dde.topology import boundary_loops
    from stages import cleanup
    from stages.state import MeshState

    st = cleanup.run(MeshState(path=Path("bench"), V=V2.copy(), F=F2.copy()), cfg.cleanup)
    same = st.V.shape == V2.shape and np.array_equal(st.V, V2)
    if same:
        mapped = loop
    else:
        dd, mapped = cKDTree(st.V).query(V2[loop])
        if dd.max() > 0:
            return None, "cleanup moved vertices of the border", False
    want = tuple(np.sort(mapped))
    for i, L in enumerate(boundary_loops(st.F, st.V.shape[0])):
        if tuple(np.sort(L.vertices)) == want:
            return i, None, same
    return None, "the border is not a boundary loop after cleanup", same


def run_dde(crop: dict, width_rel: float, overrides=()) -> dict:
    """Step 2 with the pipeline; returns the output mesh and the figures of the report."""
    from dde.errors import DDEError
    from stages.pipeline import repair_arrays

    V2, F2, loop = crop["V2"], crop["F2"], crop["loop"]
    rel = width_rel * crop["diag"] / _diag(V2)
    want = width_rel * crop["diag"]
    res: dict = {"method": "dde", "error": None, "distance_rel_cropped_diag": rel, "distance_requested": want}
    base = ["extrapolate=offset", f"extrapolate.distance_rel_diag={rel!r}"] + list(overrides)
    try:
        bid, why, same = _loop_id_after_cleanup(V2, F2, loop, _compose(base))
    except Exception as exc:
        res["error"] = f"cleanup before the run failed: {type(exc).__name__}: {exc}"
        return res
    res["cleanup_kept_vertices"] = same
    if bid is None:
        res["error"] = why
        return res
    res["border_id"] = bid
    cfg = _compose(base + [f"extrapolate.borders=[{bid}]"])
    t0 = time.perf_counter()
    try:
        st, rep = repair_arrays(V2, F2, cfg, name="bench_extrapolation")
    except DDEError as exc:
        res.update({"error": f"{type(exc).__name__}: {exc.message}", "seconds_pipeline": time.perf_counter() - t0,
                    "traceback": traceback.format_exc()})
        return res
    except Exception as exc:  # a bug, not a refusal: recorded all the same
        res.update({"error": f"internal {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}",
                    "seconds_pipeline": time.perf_counter() - t0, "traceback": traceback.format_exc()})
        return res
    res["seconds_pipeline"] = time.perf_counter() - t0
    res["seconds"] = next((s["seconds"] for s in rep["stages"] if s["name"] == "extrapolate"), None)
    res["loops"] = rep.get("loops")
    ex = rep.get("extrapolation", {})
    res["distance_reported"] = ex.get("distance")
    res["distance_unit"] = ex.get("distance_unit")
    recs = [b for b in ex.get("borders", []) if b.get("id") == bid]
    b = recs[0] if recs else {}
    res["border_record"] = {k: v for k, v in b.items() if k != "optimizer"}
    res["optimizer"] = b.get("optimizer")
    si = (rep.get("metrics") or {}).get("self_intersections") or {}
    res["self_intersections"] = si.get("self_intersections")
    res["self_intersecting_new_faces"] = si.get("self_intersecting_new_faces")
    res["new_vertices"] = int(ex.get("new_vertices", 0) or 0)
    res["new_faces"] = int(st.new_faces.sum()) if st.new_faces is not None else 0
    bm = b.get("border_moved")
    if bm:
        res["border_moved_rel_diag"] = {k: bm[k] / crop["diag"] for k in ("median", "min", "max")}
    if not b.get("extended"):
        res["error"] = f"border {bid} not extended: {b.get('reason', 'no record')}"
    elif want and res["distance_reported"] is not None and abs(res["distance_reported"] / want - 1) > 1e-6:
        res["error"] = (f"distance mismatch: the stage used {res['distance_reported']:.6g}, "
                        f"{want:.6g} was meant")
    res["V"], res["F"], res["new_mask"] = st.V, st.F, st.new_faces
    return res


def run_peer(name: str, crop: dict, timeout: float) -> dict:
    import accuracy_metrics as am
    import peers

    V2, F2, loop = crop["V2"], crop["F2"], crop["loop"]
    r = peers.fill(name, V2, F2, [loop], timeout_s=timeout)
    res = {"method": name, "error": r.error, "notes": r.notes, "seconds": r.seconds,
           "keeps_old_vertices": r.keeps_old_vertices}
    if r.V is None or r.F is None:
        return res
    new = ~np.isin(am._face_keys(r.F), am._face_keys(F2))
    res.update({"V": r.V, "F": r.F, "new_mask": new, "new_vertices": int(r.V.shape[0] - V2.shape[0]),
                "new_faces": int(new.sum())})
    try:
        res.update(am.self_intersections(r.V, r.F, new))
    except Exception as exc:
        res["notes"] = (res["notes"] + "; " if res["notes"] else "") + f"self-intersection test failed: {exc}"
    return res


# ---------------------------------------------------------------------------- the benchmark
def bench_mesh(name: str, a, peer_names) -> dict:
    from scipy.sparse.csgraph import dijkstra

    V, F, label, path = load_mesh(name)
    crop = crop_border(V, F, a.width)
    row = {"mesh": label, "file": path.name, "crop": {k: v for k, v in crop.items()
                                                     if k not in ("V2", "F2", "kept", "loop", "gt_F", "graph")},
           "methods": []}
    diag = crop["diag"]
    if crop["error"] is not None:
        print(f"{label}: {crop['error']}", flush=True)
        return row
    P, tri, B = band_samples(V, crop["gt_F"], a.samples, a.seed)
    dv = dijkstra(crop["graph"], indices=crop["kept"][crop["loop"]], min_only=True)
    dv = np.where(np.isfinite(dv), dv, np.nan)
    g = np.einsum("ij,ij->i", B, dv[crop["gt_F"][tri]])
    row["crop"]["band_samples"] = int(P.shape[0])
    row["crop"]["band_max_dist_from_new_border_rel_diag"] = float(np.nanmax(g)) / diag
    print(f"{label}: D={diag:.4g}, band {crop['removed_faces']} faces, new border {crop['new_border_edges']} edges, "
          f"cropped D'={crop['cropped_diag']:.4g}", flush=True)
    runs = [("crop only", None)] + [("dde", None)] + [(p, None) for p in peer_names]
    for m, _ in runs:  # one iteration per method
        if m == "crop only":
            res = {"method": m, "error": None, "V": crop["V2"], "F": crop["F2"], "new_vertices": 0, "new_faces": 0}
        elif m == "dde":
            res = run_dde(crop, a.width, a.dde_overrides)
        else:
            res = run_peer(m, crop, a.timeout)
        if res.get("V") is not None and res.get("F") is not None and len(res["F"]):
            try:
                res["band"] = measure_band(P, g, res["V"], res["F"], diag, a.width)
                nm = res.get("new_mask")
                if nm is not None and nm.any():
                    res["new_area_rel_band"] = float(_areas(res["V"], res["F"][nm]).sum()
                                                     / _areas(V, crop["gt_F"]).sum())
            except Exception as exc:
                res["error"] = (res["error"] + "; " if res["error"] else "") + f"measure failed: {exc}"
        for k in ("V", "F", "new_mask"):
            res.pop(k, None)
        bd = res.get("band") or {}
        print(f"  {m:18s} within 0.25%: {_pct(bd.get('within_0.25pct'))}  within 1%: {_pct(bd.get('within_1pct'))}  "
              f"mean {_pct(bd.get('mean'), 3)}  max {_pct(bd.get('max'), 3)}  "
              f"t={_num(res.get('seconds'), 3)}s {('ERROR ' + res['error']) if res.get('error') else ''}", flush=True)
        row["methods"].append(res)
    return row


def targets(rows) -> list:
    out = []
    for r in rows:
        dde = next((m for m in r["methods"] if m["method"] == "dde"), None)
        bd = (dde or {}).get("band")
        why = r["crop"].get("error") or (dde or {}).get("error")
        for tol, share, key in ((TOL_COARSE, TARGET_COARSE, "within_1pct"), (TOL_FINE, TARGET_FINE, "within_0.25pct")):
            t = f"{r['mesh']}: DDE puts >= {share:.0%} of the band within {tol:.2%} of the diagonal"
            if bd is None:
                out.append({"target": t, "measured": f"not measured ({why})", "met": False})
                continue
            v = bd[key]
            note = f" (but: {why})" if why else ""
            out.append({"target": t, "measured": f"{v:.1%}{note}", "met": bool(v >= share and not why)})
    return out


# ---------------------------------------------------------------------------- report
def _pct(x, nd=1):
    return "–" if x is None else f"{100 * x:.{nd}f}%"


def _num(x, nd=3):
    return "–" if x is None else f"{x:.{nd}f}"


def _status(m) -> str:
    if m.get("error"):
        return "**failed**: " + m["error"].replace("|", "/")
    return "ok"


def markdown(rows, tg, meta, width) -> str:
    L = ["# Border extrapolation against ground truth: crop a band, extend it back", "",
         f"Produced by `{meta['command']}` on {meta['platform']} ({meta['cpus']} CPUs), {meta['date']}.", "",
         f"Protocol (see the script's docstring): the faces with a vertex within {width:.0%} of the bounding-box "
         f"diagonal D (Dijkstra distance on the edge graph) of the scan's open border are removed (the band, the "
         f"ground truth); the cropped scan is extended by {width:.0%} × D with the pipeline's `extrapolate=offset`; "
         f"{meta['samples']:,} area-weighted samples of the band (seed {meta['seed']}) are measured against the "
         "output surface (old and new faces). Distances in % of the original D. `crop only`: the cropped mesh "
         "itself, nothing added (what is recovered for free next to the border). The peers cannot extrapolate: "
         "pointed at the border they cap it; their caps are measured the same way.", "",
         "## The crops", "",
         "| mesh | V / F | D | border edges | band faces (islands) | band area / D² | cropped V / F | "
         "cropped D' | new border edges | distance_rel_diag passed | status |",
         "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        c = r["crop"]
        dde = next((m for m in r["methods"] if m["method"] == "dde"), {})
        L.append(f"| {r['mesh']} | {c['vertices']:,} / {c['faces']:,} | {c['diag']:.4g} | {c.get('border_edges', '–')} | "
                 f"{c.get('removed_faces', '–')} ({c.get('islands', 0)}) | {_num(c.get('band_area_rel_diag2'), 4)} | "
                 f"{c.get('cropped_vertices', '–')} / {c.get('cropped_faces', '–')} | "
                 f"{_num(c.get('cropped_diag'), 4)} | {c.get('new_border_edges', '–')} | "
                 f"{_num(dde.get('distance_rel_cropped_diag'), 5)} | {c['error'] or 'ok'} |")
    L += ["", "## Band recovered", "",
          "| mesh | method | within 0.25% | within 1% | mean | p95 | max | time (s) | new vertices | "
          "new area / band area | border moved, median [min, max] | self-intersections | status |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        for m in r["methods"]:
            bd = m.get("band") or {}
            bm = m.get("border_moved_rel_diag")
            bms = f"{_pct(bm['median'], 2)} [{_pct(bm['min'], 2)}, {_pct(bm['max'], 2)}]" if bm else "–"
            si = m.get("self_intersections")
            L.append(f"| {r['mesh']} | {m['method']} | {_pct(bd.get('within_0.25pct'))} | {_pct(bd.get('within_1pct'))} | "
                     f"{_pct(bd.get('mean'), 3)} | {_pct(bd.get('p95'), 3)} | {_pct(bd.get('max'), 3)} | "
                     f"{_num(m.get('seconds'), 3)} | {m.get('new_vertices', '–')} | "
                     f"{_num(m.get('new_area_rel_band'), 2)} | {bms} | {'–' if si is None else si} | {_status(m)} |")
    L += ["", f"Time: DDE, the extrapolate stage (chart, LSCM, band, MES, step 6); peers, their fill call. "
              f"Border moved: distance of the new border's vertices to the old border (stage report), requested "
              f"{width:.2%}. Self-intersections: triangle pairs involving a new face (the pipeline's metric).", ""]
    L += ["## Error by distance from the cropped border (mean / max, % of D)", ""]
    bins = None
    for r in rows:
        for m in r["methods"]:
            if m.get("band"):
                bins = m["band"]["bins"]
                break
        if bins:
            break
    if bins:
        heads = [f"{100 * b['lo']:.0f}–{100 * b['hi']:.0f}%" if b["hi"] is not None else f"≥ {100 * b['lo']:.0f}%"
                 for b in bins]
        L += ["| mesh | method | " + " | ".join(heads) + " |", "|---|---|" + "---|" * len(heads)]
        for r in rows:
            for m in r["methods"]:
                if not m.get("band"):
                    continue
                cells = [("–" if b["mean"] is None else f"{_pct(b['mean'], 3)} / {_pct(b['max'], 3)}")
                         for b in m["band"]["bins"]]
                L.append(f"| {r['mesh']} | {m['method']} | " + " | ".join(cells) + " |")
        L += ["", "Samples per bin: " + "; ".join(
            f"{r['mesh']} " + ", ".join(str(b["samples"]) for b in next(m for m in r["methods"] if m.get("band"))["band"]["bins"])
            for r in rows if any(m.get("band") for m in r["methods"])) + ". Distance from the cropped border: "
              "Dijkstra on the scan's edges from the new border's vertices, linear in each band triangle "
              "(an overestimate of the geodesic distance, hence the overflow bin).", ""]
    L += ["## Targets", "", "| target | measured | met |", "|---|---|---|"]
    L += [f"| {t['target']} | {t['measured']} | {'yes' if t['met'] else '**no**'} |" for t in tg]
    ref = [(mesh, p, v) for (mesh, p), v in ISSUE_REFERENCE.items()]
    if ref:
        L += ["", "## The issue's peer figures next to this run's", "",
              "| mesh | peer | issue: within 0.25% / 1% | here: within 0.25% / 1% |", "|---|---|---|---|"]
        for mesh, p, (f, c) in ref:
            here = next((m for r in rows if r["mesh"] == mesh for m in r["methods"] if m["method"] == p), None)
            bd = (here or {}).get("band") or {}
            h = (f"{_pct(bd.get('within_0.25pct'))} / {_pct(bd.get('within_1pct'))}" if bd else
                 ("not run" if here is None else f"failed: {here.get('error')}"))
            L.append(f"| {mesh} | {p} | {f:.1%} / {c:.1%} | {h} |")
    if meta.get("skipped_peers"):
        L += ["", "Peers skipped: " + "; ".join(f"`{k}`: {v}" for k, v in meta["skipped_peers"].items())]
    notes = [(r["mesh"], m["method"], m["notes"]) for r in rows for m in r["methods"] if m.get("notes")]
    if notes:
        L += ["", "## Peer notes", ""] + [f"- {a} / `{b}`: {c}" for a, b, c in notes]
    L += ["", "## Versions", "", "| package | version |", "|---|---|"]
    L += [f"| {k} | {v} |" for k, v in meta["versions"].items()]
    return "\n".join(L) + "\n"


def _versions() -> dict:
    from stages.pipeline import versions
    vers = versions(("dde-pipeline", "numpy", "scipy", "open3d",
                     "libigl", "triangle", "cholespy", "shapely", "hydra-core"), with_platform=False)
    try:
        import peers
        vers.update({f"peer {k}": v for k, v in peers.versions().items()})
    except Exception:
        pass
    return vers


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--meshes", nargs="+", default=list(MESHES),
                    help=f"short names ({', '.join(MESHES)}), files of the shared folder or paths")
    ap.add_argument("--width", type=float, default=0.05, help="band width, fraction of the bbox diagonal")
    ap.add_argument("--samples", type=int, default=20000, help="samples on the band (area-weighted)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the band's samples")
    ap.add_argument("--peers", nargs="*", default=list(DEFAULT_PEERS),
                    help="peers of scripts/peers.py to cap the border with (none: --peers)")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per peer fill")
    ap.add_argument("--dde-overrides", nargs="*", default=[], help="extra pipeline overrides for DDE")
    ap.add_argument("--out", default=str(ROOT / "benchmarks"))
    a = ap.parse_args(argv)
    if not SHARED.exists():
        print(f"skipped: {SHARED} is not available (the scans live in ../shared/data or $DDE_SHARED_DATA)",
              file=sys.stderr)
        return 2
    skipped, peer_names = {}, []
    if a.peers:
        try:
            import peers
            avail = peers.available()
        except Exception as exc:
            avail = {p: f"scripts/peers.py unusable: {exc}" for p in a.peers}
        for p in a.peers:
            why = avail.get(p, f"unknown peer {p!r}")
            if why is None:
                peer_names.append(p)
            else:
                skipped[p] = why
                print(f"peer {p} skipped: {why}", file=sys.stderr)
    t0 = time.perf_counter()
    rows = []
    for name in a.meshes:  # one mesh at a time
        try:
            rows.append(bench_mesh(name, a, peer_names))
        except Exception as exc:  # an unreadable mesh: recorded, the others still run
            print(f"{name}: ERROR {type(exc).__name__}: {exc}", file=sys.stderr)
            rows.append({"mesh": name, "file": name, "methods": [],
                         "crop": {"error": f"{type(exc).__name__}: {exc}", "vertices": 0, "faces": 0, "diag": 0.0}})
    tg = targets(rows)
    meta = {"command": "python scripts/bench_extrapolation.py " + " ".join(sys.argv[1:] if argv is None else argv),
            "platform": platform.platform(), "cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M"),
            "width": a.width, "samples": a.samples, "seed": a.seed, "tolerances": [TOL_FINE, TOL_COARSE],
            "targets": {"within_0.25pct": TARGET_FINE, "within_1pct": TARGET_COARSE},
            "skipped_peers": skipped, "dde_overrides": a.dde_overrides, "versions": _versions(),
            "seconds_total": time.perf_counter() - t0}
    md_text = markdown(rows, tg, meta, a.width)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "extrapolation.md").write_text(md_text)
    (out / "extrapolation.json").write_text(json.dumps({"meta": meta, "targets": tg, "rows": rows,
                                                        "issue_reference": {f"{k[0]}/{k[1]}": v for k, v in
                                                                            ISSUE_REFERENCE.items()}},
                                                       indent=1, default=json_default))
    print()
    print(md_text)
    print("targets:")
    for t in tg:
        print(f"  {'met   ' if t['met'] else 'MISSED'}  {t['target']}: {t['measured']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
