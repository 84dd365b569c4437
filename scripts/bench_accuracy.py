#!/usr/bin/env python3
"""Hole filling against ground truth, DDE beside the peer tools, on the same holes.

    python scripts/bench_accuracy.py [--meshes NAME ...] [--radii R ...] [-k K]
                                     [--virtual NAME ...] [--methods M ...] [--timeout S]

Cases (``scripts/accuracy_cases.py``): geodesic discs cut into complete real meshes at
2 %, 5 % and 10 % of the bounding-box diagonal, and multi-view virtual scans, each with
its exact ground truth.  Every case is filled by DDE (the pipeline's own stages, with the
default config, filling exactly the case's holes) and by every peer of
``scripts/peers.py`` that imports here (``pip install .[bench]``), then measured by
``scripts/accuracy_metrics.py``: RMS and Hausdorff distances from the ground truth to the
fill and back (‰ of the diagonal), mean normal deviation, minimum angle of the new
triangles, self-intersections, validity, and the time of the fill call.

Fragment cases (``accuracy_cases.fragment_cases``, ``--fragments``): complete scans cut
into 2 or 3 fragments by strips 1-2 % of the diagonal wide, joined by DDE's ``blend``
stage and measured against the removed strips; no peer bridges fragments (each fills
the holes of one fragment), so their column is the distance from the strips to the
fragments left as they are.  ``--fragments-only`` runs just these (no peer needed) and
writes ``benchmarks/accuracy_fragments.md`` / ``.json``.

Writes ``benchmarks/accuracy.md`` (medians per mesh and radius, the targets next to the
measured values, versions) and ``benchmarks/accuracy.json`` (every case and method).
Nothing is tuned to flatter DDE: a method that fails or leaves a hole open is counted as
such, and its distances are not in the medians.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "tests"))

import accuracy_cases as ac  # noqa: E402
import accuracy_metrics as am  # noqa: E402
import peers  # noqa: E402


_CONFIGS: dict = {}


def _config(overrides: tuple):
    """The composed pipeline config, once per set of overrides (composing takes ~0.6 s)."""
    from conftest import compose

    if overrides not in _CONFIGS:
        _CONFIGS[overrides] = compose(["input=bench"] + list(overrides))
    return _CONFIGS[overrides]


def dde_fill(V, F, holes, overrides=(), info: dict | None = None):
    """Fill exactly ``holes`` with the pipeline's stages (default config).

    Returns ``(V_out, F_out, new_face_mask, seconds, error)``; ``seconds`` is the time of
    the charts, dde and merge stages (the fill itself, not loading or measuring).
    ``info``: a dict that receives the final ``MeshState`` (``"state"``: its charts and
    fills), for measures of the fill that need the parameterization.
    """
    from dde.errors import DDEError
    from stages import charts, dde, holes as holes_stage, merge
    from stages.state import MeshState

    cfg = _config(tuple(overrides))
    st = MeshState(path=Path("bench"), V=np.asarray(V, float), F=np.asarray(F, np.int64))
    st = holes_stage.run(st, cfg.holes)
    want = {tuple(np.sort(h)) for h in holes}
    for L in st.loops:  # only the case's holes are filled; the rest are borders
        L.kind = "hole" if tuple(np.sort(L.vertices)) in want else "border"
    t0 = time.perf_counter()
    try:
        st = charts.run(st, cfg.charts)
        st = dde.run(st, cfg)
        st = merge.run(st, None)
    except DDEError as exc:
        return None, None, None, time.perf_counter() - t0, f"{type(exc).__name__}: {exc.message}"
    dt = time.perf_counter() - t0
    if info is not None:
        info["state"] = st
    unfilled = [L.id for L in st.loops if L.kind == "hole" and not L.filled]
    err = f"{len(unfilled)} of {len(want)} holes not filled" if unfilled else None
    return st.V, st.F, st.new_faces, dt, err


DDE_OVERRIDES: list = []


def run_method(name, case, timeout):
    if name == "dde":
        V, F, mask, sec, err = dde_fill(case.V_holed, case.F_holed, case.holes, DDE_OVERRIDES)
        return V, F, mask, sec, err, ""
    r = peers.fill(name, case.V_holed, case.F_holed, case.holes, timeout_s=timeout)
    return r.V, r.F, None, r.seconds, r.error, r.notes


def bench(cases, methods, timeout):
    rows = []
    for c in cases:  # one iteration per case
        for m in methods:
            V, F, mask, sec, err, notes = run_method(m, c, timeout)
            rec = {"case": c.name, "mesh": c.mesh, "kind": c.kind, "radius_rel": c.radius_rel,
                   "hole_edges": int(sum(len(h) for h in c.holes)), "holes": len(c.holes),
                   "method": m, "error": err, "notes": notes, "seconds": sec}
            if V is not None and F is not None:
                try:
                    rec.update(am.measure(c, V, F, new_face_mask=mask, seconds=sec))
                except Exception as exc:  # a result the metrics cannot read is a failure
                    rec["error"] = (err + "; " if err else "") + f"measure failed: {exc}"
            rows.append(rec)
            print(f"{c.name:28s} {m:20s} rms={rec.get('gt_to_fill_rms_permille', float('nan')):8.3f}‰ "
                  f"valid={rec.get('valid')} t={sec:.3f}s {('ERROR ' + err) if err else ''}", flush=True)
    return rows


OPEN_GAP = "peers (gap left open)"


def dde_blend(V, F, overrides=()):
    """Join the fragments with the pipeline's *blend* stage (``blend=auto``, defaults).
    Returns ``(V_out, F_out, new_face_mask, seconds, error, report)``."""
    from dde.errors import DDEError
    from stages.pipeline import repair_arrays

    cfg = _config(("blend=auto", "chain=[blend]") + tuple(overrides))
    t0 = time.perf_counter()
    try:
        st, rep = repair_arrays(V, F, cfg)
    except DDEError as exc:
        return None, None, None, time.perf_counter() - t0, f"{type(exc).__name__}: {exc.message}", {}
    dt = time.perf_counter() - t0
    b = rep["blend"]
    err = None if b["components_after"] == 1 else \
        f"{b['components_after']} components left ({[x.get('reason') for x in b['blends'] if not x['blended']]})"
    mask = st.new_faces if st.new_faces is not None else np.zeros(st.F.shape[0], dtype=bool)
    return st.V, st.F, mask, dt, err, b


def bench_fragments(cases):
    """The fragment cases: DDE's blend measured against the removed strips, and the
    distance from the strips to the fragments as they are (what every peer leaves: a
    hole filler closes holes of one fragment, none bridges two)."""
    from dde.topology import face_components

    rows = []
    for c in cases:  # one iteration per case
        V, F, mask, sec, err, b = dde_blend(c.V_holed, c.F_holed, DDE_OVERRIDES)
        rec = {"case": c.name, "mesh": c.mesh, "kind": c.kind, "gap_rel": c.radius_rel,
               "fragments": c.info.get("fragments"), "method": "dde", "error": err, "seconds": sec}
        if V is not None:
            try:
                m = am.measure(c, V, F, new_face_mask=mask, seconds=sec, only_at_holes=False)
                comps = face_components(F, V.shape[0])[0]
                m["components_out"] = int(comps)
                # valid for a blend: one component, edge-manifold, oriented, nothing old moved or lost
                m["valid"] = bool(comps == 1 and m["edge_manifold"] and m["oriented"] and m["moved_old_vertices"] == 0
                                  and m["old_faces_missing"] == 0 and m["self_intersections"] == 0)
                rec.update({k: m[k] for k in ("gt_to_fill_rms_permille", "gt_to_fill_max_permille",
                                              "fill_to_gt_rms_permille", "fill_to_gt_max_permille",
                                              "hausdorff_permille", "normal_deviation_mean_deg", "min_angle_deg",
                                              "new_vertices", "new_faces", "components_out", "valid",
                                              "self_intersections")})
                done = [x for x in b.get("blends", []) if x.get("blended")]
                rec["gap_width_median_permille"] = (done[0]["gap_width"]["median"] * 1000.0 / c.diag
                                                    if done and done[0]["gap_width"]["median"] is not None else None)
            except Exception as exc:  # a result the metrics cannot read is a failure
                rec["error"] = (err + "; " if err else "") + f"measure failed: {exc}"
        rows.append(rec)
        # the gap left open: distance from the removed strips to the fragments themselves
        Pg, _, wg = am._weighted_samples(c.gt_V, c.gt_F, am.SAMPLES)
        dg, _ = am._closest_on(c.V_holed, c.F_holed)(Pg)
        pm = 1000.0 / c.diag
        rows.append({"case": c.name, "mesh": c.mesh, "kind": c.kind, "gap_rel": c.radius_rel,
                     "fragments": c.info.get("fragments"), "method": OPEN_GAP,
                     "error": "no peer bridges fragments (they fill the holes of one fragment)",
                     "gt_to_output_rms_permille": am._rms(dg, wg) * pm,
                     "gt_to_output_max_permille": float(dg.max()) * pm,
                     "components_out": c.info.get("fragments"), "valid": False})
        print(f"{c.name:28s} dde rms={rec.get('gt_to_fill_rms_permille', float('nan')):8.3f}‰ "
              f"valid={rec.get('valid')} t={sec:.3f}s {('ERROR ' + err) if err else ''}", flush=True)
    return rows


def fragments_markdown(rows, rejections=()) -> list:
    if not rows and not rejections:
        return []
    lines = ["## Fragments: blending across gaps (paper §1.2, Figure 6)", "",
             "Complete scans cut into 2 or 3 fragments by wavy strips (gap = strip width, ‰ of the diagonal "
             "as measured between the borders); ground truth: the removed strips. DDE: the `blend=auto` stage. "
             "No peer bridges fragments: each one only fills the holes of a single fragment, so every peer "
             "leaves the gap open; its column is the distance from the removed strip to the fragments as they "
             "are (the surface nearest to the ground truth when nothing is added).", "",
             "| case | fragments | gap (‰) | DDE valid | DDE GT→fill RMS / max (‰) | DDE fill→GT RMS / max (‰) "
             "| DDE new vertices | DDE s | peers: GT→output RMS / max, gap open (‰) |",
             "|---|---|---|---|---|---|---|---|---|"]
    by = {}
    for r in rows:
        by.setdefault(r["case"], {})[r["method"]] = r
    for name, d in by.items():
        a, o = d.get("dde", {}), d.get(OPEN_GAP, {})
        lines.append(f"| {name} | {a.get('fragments')} | {fmt(a.get('gap_width_median_permille'), 1)} | "
                     f"{a.get('valid')}{' (' + a['error'] + ')' if a.get('error') else ''} | "
                     f"{fmt(a.get('gt_to_fill_rms_permille'))} / {fmt(a.get('gt_to_fill_max_permille'), 2)} | "
                     f"{fmt(a.get('fill_to_gt_rms_permille'))} / {fmt(a.get('fill_to_gt_max_permille'), 2)} | "
                     f"{a.get('new_vertices', '–')} | {fmt(a.get('seconds'), 2)} | "
                     f"{fmt(o.get('gt_to_output_rms_permille'))} / {fmt(o.get('gt_to_output_max_permille'), 2)} |")
    if rejections:
        lines += ["", "Not fragment cases (not in the table):", ""] + [f"- {r}" for r in rejections]
    return lines + [""]


def _median(vals):
    v = [x for x in vals if x is not None and np.isfinite(x)]
    return float(np.median(v)) if v else None


def summarize(rows, methods):
    """Medians per (mesh, radius) and method, over the cases where the method succeeded."""
    groups = {}
    for r in rows:
        key = (r["mesh"], r["kind"], r["radius_rel"])
        groups.setdefault(key, {}).setdefault(r["method"], []).append(r)
    out = []
    for (mesh, kind, rad), by in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1], kv[0][2] or 0)):
        row = {"mesh": mesh, "kind": kind, "radius_rel": rad, "methods": {}}
        for m in methods:
            rs = by.get(m, [])
            ok = [r for r in rs if not r.get("error") and r.get("valid") is not None]
            valid = [r for r in ok if r.get("valid")]
            row["methods"][m] = {
                "cases": len(rs), "ok": len(ok), "valid": len(valid),
                "gt_to_fill_rms": _median([r.get("gt_to_fill_rms_permille") for r in ok]),
                "gt_to_fill_rms_valid": _median([r.get("gt_to_fill_rms_permille") for r in valid]),
                "gt_to_fill_max": _median([r.get("gt_to_fill_max_permille") for r in ok]),
                "fill_to_gt_rms": _median([r.get("fill_to_gt_rms_permille") for r in ok]),
                "fill_to_gt_max": _median([r.get("fill_to_gt_max_permille") for r in ok]),
                "normal_dev": _median([r.get("normal_deviation_mean_deg") for r in ok]),
                "min_angle": _median([r.get("min_angle_deg") for r in ok]),
                "self_intersections": int(sum(r.get("self_intersections") or 0 for r in ok)),
                "seconds": _median([r.get("seconds") for r in rs]),
            }
        out.append(row)
    return out


def targets(summary, rows, methods):
    """The issue's targets, each with its measured value.

    Accuracy is compared on paired cases: for each peer, the median RMS of DDE and of the
    peer over the cases of the group where both gave a valid result; the best peer is the
    one with the lowest such median.  A peer valid on fewer than half of the group's cases
    is left out of "best" (and listed), so a peer cannot win by failing the hard holes.
    """
    peers_ = [m for m in methods if m != "dde"]
    by = {}
    for r in rows:
        by.setdefault((r["mesh"], r["kind"], r["radius_rel"]), {}).setdefault(r["case"], {})[r["method"]] = r
    out = []
    ok = lambda r: r is not None and not r.get("error") and bool(r.get("valid"))
    for (mesh, kind, rad), cases in sorted(by.items(), key=lambda kv: (kv[0][0], kv[0][1], kv[0][2] or 0)):
        if kind != "cut" or rad not in (0.05, 0.10):
            continue
        best, skipped = None, []
        for p in peers_:
            pairs = [(c["dde"]["gt_to_fill_rms_permille"], c[p]["gt_to_fill_rms_permille"])
                     for c in cases.values() if ok(c.get("dde")) and ok(c.get(p))]
            valid_p = sum(ok(c.get(p)) for c in cases.values())
            if valid_p * 2 < len(cases):
                skipped.append(f"{p} ({valid_p}/{len(cases)} valid)")
                continue
            if not pairs:
                continue
            d, q = float(np.median([x for x, _ in pairs])), float(np.median([y for _, y in pairs]))
            if best is None or q < best[2]:
                best = (p, d, q, len(pairs))
        dde_valid = sum(ok(c.get("dde")) for c in cases.values())
        if best is None:
            out.append({"target": f"accuracy {mesh} r={rad:.0%}: DDE median RMS <= best peer",
                        "measured": f"no paired valid case (DDE valid on {dde_valid}/{len(cases)})", "met": False})
            continue
        p, d, q, n = best
        note = f"; not ranked: {', '.join(skipped)}" if skipped else ""
        out.append({"target": f"accuracy {mesh} r={rad:.0%}: DDE median RMS <= best peer",
                    "measured": f"DDE {d:.3f}‰ vs {p} {q:.3f}‰ on {n} paired cases "
                                f"(DDE valid {dde_valid}/{len(cases)}){note}",
                    "met": bool(d <= q and dde_valid == len(cases))})
    # speed: DDE within 2x of CGAL on holes of up to 1000 edges
    for cg in ("cgal_c1", "cgal_c2"):
        if cg not in methods:
            continue
        ratios = []
        by_case = {}
        for r in rows:
            by_case.setdefault(r["case"], {})[r["method"]] = r
        for cname, by in by_case.items():
            if "dde" in by and cg in by and by[cg]["hole_edges"] <= 1000 and not by[cg].get("error") \
                    and not by["dde"].get("error") and by[cg]["seconds"] > 0:
                ratios.append(by["dde"]["seconds"] / by[cg]["seconds"])
        med = _median(ratios)
        out.append({"target": f"speed: DDE time / {cg} time <= 2 (holes up to 1000 edges, median over cases)",
                    "measured": f"{med if med is None else round(med, 2)} over {len(ratios)} cases",
                    "met": bool(med is not None and med <= 2.0)})
    return out


def fmt(x, nd=3):
    return "–" if x is None else (f"{x:.{nd}f}" if abs(x) < 1000 else f"{x:.0f}")


def markdown(summary, tg, methods, meta):
    lines = ["# Hole filling against ground truth: DDE and its peers", "",
             f"Produced by `{meta['command']}` on {meta['platform']} ({meta['cpus']} CPUs), {meta['date']}.", "",
             *([f"Machine load (1-minute load average) at the start and the end of the run: "
                f"{meta['load_average_1min'][0]:.1f} and {meta['load_average_1min'][1]:.1f} on {meta['cpus']} CPUs; "
                "DDE and its peers ran in turn on each case, so the time ratios are measured under the same "
                "load, the absolute times are inflated by it.", ""] if meta.get("load_average_1min") else []),
             "Distances in ‰ of the bounding-box diagonal, medians over the cases of each row where the "
             "method returned a result (`ok`); `valid`: closed at the holes, edge-manifold, oriented, no old "
             "vertex moved. GT→fill: from the removed ground-truth surface to the new faces; fill→GT: back.", ""]
    for label, why in (meta.get("skipped_meshes") or {}).items():
        lines += [f"`{label}` gave no case and is not in the tables: {why}", ""]
    for label, c in (meta.get("cleaned") or {}).items():
        b, cl = c["before"], c["cleanup"]
        split = "; ".join(
            ([f"its {c['welded_vertices']} coincident border vertices were welded (a mesh read face by "
              "face, such as a binary STL, is a soup of one-face pieces otherwise)"] if c.get("welded_vertices") else [])
            + ([f"its {c['pinched_split']} pinched vertices were split, one vertex per fan, since "
                "the peers' half-edge meshes refuse them"] if c.get("pinched_split") else []))
        if not cl:  # an oriented edge-manifold as read: welded, or its pinched vertices split
            lines += [f"`{label}`: {split}.", ""]
            continue
        lines += [f"`{label}` was not an oriented edge-manifold as read ({b['non_manifold_edges']} non-manifold, "
                  f"{b['misoriented_edges']} misoriented edges): its cases are cut from the output of the "
                  f"pipeline's cleanup stage ({cl.get('vertices', '?')} vertices, {cl.get('faces', '?')} faces; "
                  f"{cl.get('faces_removed', '?')} faces removed), what DDE itself fills, and so are the peers'"
                  + (f"; {split}" if split else "") + ".", ""]
    lines += ["## Median RMS distance, ground truth → fill (‰)", "",
              "| mesh | kind | radius | " + " | ".join(methods) + " |",
              "|---|---|---|" + "---|" * len(methods)]
    for g in summary:
        vals = []
        best = min((g["methods"][m]["gt_to_fill_rms"] for m in methods
                    if g["methods"][m]["gt_to_fill_rms"] is not None), default=None)
        for m in methods:
            x = g["methods"][m]
            s = fmt(x["gt_to_fill_rms"])
            if x["gt_to_fill_rms"] is not None and x["gt_to_fill_rms"] == best:
                s = f"**{s}**"
            vals.append(f"{s} ({x['valid']}/{x['cases']})")
        rad = "–" if g["radius_rel"] is None else f"{g['radius_rel']:.0%}"
        lines.append(f"| {g['mesh']} | {g['kind']} | {rad} | " + " | ".join(vals) + " |")
    lines += ["", "(in brackets: valid results / cases; the medians include the invalid results, which the "
              "targets do not count: see the next table)", ""]
    lines += ["## Median RMS distance, ground truth → fill, valid results only (‰)", "",
              "Only the cases where the method's result is valid (closed at the holes, edge-manifold, oriented, "
              "no old vertex moved, no self-intersection); `–`: no valid result.", "",
              "| mesh | kind | radius | " + " | ".join(methods) + " |",
              "|---|---|---|" + "---|" * len(methods)]
    for g in summary:
        vals = [g["methods"][m].get("gt_to_fill_rms_valid") for m in methods]
        best = min((v for v in vals if v is not None), default=None)
        cells = [("–" if v is None else (f"**{fmt(v)}**" if v == best else fmt(v))) + f" ({g['methods'][m]['valid']})"
                 for m, v in zip(methods, vals)]
        rad = "–" if g["radius_rel"] is None else f"{g['radius_rel']:.0%}"
        lines.append(f"| {g['mesh']} | {g['kind']} | {rad} | " + " | ".join(cells) + " |")
    lines.append("")
    for title, key, nd in [("Median Hausdorff-type maximum, ground truth → fill (‰)", "gt_to_fill_max", 2),
                           ("Median RMS, fill → ground truth (‰)", "fill_to_gt_rms", 3),
                           ("Median mean normal deviation (degrees)", "normal_dev", 2),
                           ("Median minimum angle of the new triangles (degrees)", "min_angle", 1),
                           ("Median time of the fill call (seconds)", "seconds", 3)]:
        lines += [f"## {title}", "", "| mesh | kind | radius | " + " | ".join(methods) + " |",
                  "|---|---|---|" + "---|" * len(methods)]
        for g in summary:
            rad = "–" if g["radius_rel"] is None else f"{g['radius_rel']:.0%}"
            lines.append(f"| {g['mesh']} | {g['kind']} | {rad} | "
                         + " | ".join(fmt(g["methods"][m][key], nd) for m in methods) + " |")
        lines.append("")
    lines += ["## Self-intersections involving new faces (sum over cases)", "",
              "| mesh | radius | " + " | ".join(methods) + " |", "|---|---|" + "---|" * len(methods)]
    for g in summary:
        rad = "–" if g["radius_rel"] is None else f"{g['radius_rel']:.0%}"
        lines.append(f"| {g['mesh']} | {rad} | " + " | ".join(str(g["methods"][m]["self_intersections"])
                                                            for m in methods) + " |")
    lines += ["", "## Targets", "",
              "Rule for the accuracy rows: for each peer, the medians of DDE's and the peer's RMS over the cases of "
              "the row where *both* results are valid (paired); the best peer is the one with the lowest such "
              "median; a peer valid on fewer than half of the row's cases is not ranked (listed as such), so it "
              "cannot win by failing the hard holes; the row is met when DDE's paired median is no worse and DDE "
              "is valid on every case of the row. Invalid results never count for or against a target.", "",
              "| target | measured | met |", "|---|---|---|"]
    lines += [f"| {t['target']} | {t['measured']} | {'yes' if t['met'] else '**no**'} |" for t in tg]
    lines += ["", "## Versions", "", "| package | version |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in meta["versions"].items()]
    lines += ["", "## Peer settings", ""] + [f"- `{k}`: {v}" for k, v in peers.PEERS.items() if k in methods]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--meshes", nargs="*", default=None, help="cut meshes (default: all of accuracy_cases)")
    ap.add_argument("--radii", nargs="+", type=float, default=list(ac.RADII))
    ap.add_argument("-k", type=int, default=ac.K_SEEDS, help="seeds per mesh and radius")
    ap.add_argument("--virtual", nargs="*", default=None, help="meshes to virtual-scan (default: accuracy_cases')")
    ap.add_argument("--methods", nargs="+", default=None, help="dde and peers (default: dde + every available peer)")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per peer fill")
    ap.add_argument("--dde-overrides", nargs="*", default=[], help="pipeline overrides for DDE, e.g. charts.ring_width_edges=5")
    ap.add_argument("--fragments", nargs="*", default=None,
                    help="meshes cut into fragments for the blend cases (default: accuracy_cases')")
    ap.add_argument("--fragments-only", action="store_true", help="run the blend cases only (no peer needed)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks"))
    ap.add_argument("--report-only", action="store_true", help="rewrite accuracy.md from accuracy.json")
    a = ap.parse_args(argv)
    DDE_OVERRIDES[:] = a.dde_overrides
    if a.report_only:
        d = json.loads((Path(a.out) / "accuracy.json").read_text())
        methods = list(d["summary"][0]["methods"]) if d["summary"] else []
        summ = summarize(d["rows"], methods)  # recomputed: the medians follow this script's rules
        tg = targets(summ, d["rows"], methods)
        text = markdown(summ, tg, methods, d["meta"]) + "\n".join(
            fragments_markdown(d.get("fragment_rows", []), d["meta"].get("fragment_rejections", [])))
        (Path(a.out) / "accuracy.md").write_text(text)
        print(text)
        return 0
    names = a.meshes if a.meshes is not None else None
    # the blend cases: the default meshes' in the full run (and with --fragments-only),
    # none when --meshes names the user's own (as for the virtual scans)
    frag_names = (tuple(a.fragments) if a.fragments is not None
                  else ac.FRAGMENT_MESHES if names is None or a.fragments_only else ())
    shared_names = [n for n in list(names or ac.MESHES) + list(a.virtual or []) + list(frag_names)
                    if n.split(":", 1)[-1] in ac.MESHES]
    if shared_names and not ac.bo.SHARED.exists():
        print(f"{ac.bo.SHARED} is not available, and {', '.join(sorted(set(shared_names)))} "
              "are meshes of ../shared/data (give your own with --meshes, --virtual scan:<file> "
              "or --fragments <file>, or set DDE_SHARED_DATA)", file=sys.stderr)
        return 2
    avail = peers.available()
    methods = a.methods or (["dde"] + [p for p, why in avail.items() if why is None])
    for p, why in avail.items():
        if why is not None:
            print(f"peer {p} unavailable: {why}", file=sys.stderr)
    frag_rows = bench_fragments(ac.fragment_cases(frag_names))
    if a.fragments_only:
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        text = "\n".join(["# Blending fragments against ground truth", "",
                           f"Produced by `python scripts/bench_accuracy.py {' '.join(sys.argv[1:] if argv is None else argv)}`"
                           f" on {platform.platform()}, {time.strftime('%Y-%m-%d %H:%M')}.", ""]
                          + fragments_markdown(frag_rows, ac.FRAGMENT_REJECTIONS))
        (out / "accuracy_fragments.md").write_text(text)
        (out / "accuracy_fragments.json").write_text(json.dumps({"rows": frag_rows,
                                                                 "rejections": ac.FRAGMENT_REJECTIONS},
                                                                indent=1, default=float))
        print()
        print(text)
        return 0
    cases = ac.make_cases(names, radii=tuple(a.radii), k=a.k, virtual=a.virtual)
    if not cases:
        print("no case to measure" + "".join(f"\n  {m}: {why}" for m, why in ac.SKIPPED_MESHES.items()),
              file=sys.stderr)
        return 2
    print(f"{len(cases)} cases, methods: {', '.join(methods)}", flush=True)
    load0 = __import__("os").getloadavg()[0]  # other processes inflate every timing: recorded
    rows = bench(cases, methods, a.timeout)
    summ = summarize(rows, methods)
    tg = targets(summ, rows, methods)
    import importlib.metadata as md
    vers = {"python": sys.version.split()[0]}
    for pkg in ("dde-pipeline", "numpy", "scipy", "open3d", "libigl", "triangle", "cholespy"):
        try:
            vers[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            vers[pkg] = None
    vers.update({f"peer {k}": v for k, v in peers.versions().items()})
    meta = {"command": "python scripts/bench_accuracy.py " + " ".join(sys.argv[1:] if argv is None else argv),
            "platform": platform.platform(), "cpus": __import__("os").cpu_count(),
            "date": time.strftime("%Y-%m-%d %H:%M"), "versions": vers,
            "load_average_1min": [load0, __import__("os").getloadavg()[0]], "cleaned": ac.CLEANED,
            "skipped_meshes": dict(ac.SKIPPED_MESHES)}
    if ac.FRAGMENT_REJECTIONS:
        meta["fragment_rejections"] = list(ac.FRAGMENT_REJECTIONS)
    md_text = markdown(summ, tg, methods, meta) + "\n".join(fragments_markdown(frag_rows, ac.FRAGMENT_REJECTIONS))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "accuracy.md").write_text(md_text)
    (out / "accuracy.json").write_text(json.dumps({"meta": meta, "summary": summ, "targets": tg, "rows": rows,
                                                   "fragment_rows": frag_rows},
                                                  indent=1, default=float))
    print()
    print(md_text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
