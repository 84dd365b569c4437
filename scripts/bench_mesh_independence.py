#!/usr/bin/env python3
"""Mesh independence of the fill (issue 3 item 6): coarse and refined fills of one hole.

    python scripts/bench_mesh_independence.py [--cases NAME ...] [--wide] [--scan PATH ...] [--scales A B] [--out DIR]

Lévy 2003 (§2.3) claims that "the global shape of the surface is not affected by the
discretization".  For each real hole, the hole is filled twice, with
``FillOptions(area_scale=1)`` and ``area_scale=0.25`` (four times as many new
triangles), for both energy weightings of :mod:`dde.energy` (``paper``: ω = 1/(A+A'),
``consistent``: ω = 3|e|²/(4(A+A'))), with Newton to relative gradient 1e-8.  The two
patches share the hole's outline; the table gives their symmetric Hausdorff distance in
% of the scan's bounding-box diagonal.  Target: < 0.1 %.

Distances are point-to-triangle: every new triangle is sampled on a barycentric grid
(``--samples`` subdivisions per edge, 45 points per triangle by default, vertices
included) and each sample's distance to the other patch is the exact distance to the
nearest of the candidate triangles found through a k-d tree on sample points (an upper
bound of the true distance, so the Hausdorff figure is conservative).

Every fill starts from the pipeline's initial guess (``FillOptions.initial_guess``,
biharmonic), and one more row gives the default weighting from the harmonic guess.  For
reference the table also gives the Hausdorff distance between the two initial guesses, the largest move of the optimizer (fill vs. its initial guess), and,
for a cut hole, the distance from the fill to the surface that was removed.

Two more rows fill each hole as the pipeline does (:func:`pipeline_patch`: the options of
``pipeline.yaml``, steps 3-6 and then the inner fairness of §2.4, off and on).

Cases: the largest natural hole of ``bunny_zipper.ply`` and a 5 % / 10 % geodesic disc cut
into ``demosthenes_bust.obj`` (see ``bench_optimizers.py``); with ``--wide``, the pipeline
rows on 24 more cuts (5 % and 10 % at two seeds on six shared meshes).  ``--scan`` adds
a column per mesh file of the user's (or ``pymeshlab:<sample>``), as in
``bench_optimizers.py --scan``: its largest natural hole, or the next one when a fill
fails, or a 5 % disc cut into it when it has none (no ``../shared/data`` needed then).
Writes ``benchmarks/mesh_independence.md`` and ``.json`` (``outputs/bench_mesh_independence``
when only ``--scan`` columns run).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import bench_optimizers as bo  # noqa: E402  (cases, local system, shared data folder)

WEIGHTINGS = ("paper", "consistent")
HARMONIC_ROW = "consistent, harmonic start"  # the comparison row: FillOptions.initial_guess="harmonic"
# the pipeline's whole fill (pipeline_patch), with §2.4 off and on; the pipeline's default is
# the row whose override matches configs/fill/default.yaml
PIPELINE_ROWS = {"pipeline: steps 3-6": ("fill.inner_fairness=false",),
                 "pipeline: steps 3-6 + §2.4": ("fill.inner_fairness=true",)}
TARGET_PERCENT = 0.1

CASES = {
    "bunny_zipper": lambda: bo.natural_hole_case("bunny_zipper", bo.SHARED / "bunny_zipper.ply"),
    "demosthenes_5": lambda: bo.cut_case("demosthenes_5", bo.SHARED / "demosthenes_bust.obj", 0.05),
    "demosthenes_10": lambda: bo.cut_case("demosthenes_10", bo.SHARED / "demosthenes_bust.obj", 0.10),
}
# --wide: more real holes, geodesic discs of 5 % and 10 % of the diagonal on every shared mesh,
# at the 2nd and 3rd seeds of a farthest-point sampling (Dijkstra) from the border, or from
# vertex 0 on a closed mesh (the 1st is the default seed of bench_optimizers.cut_case, that of
# the named demosthenes cases); the pipeline rows only
WIDE_MESHES = {"face_scan": "face_scan.off", "kitten": "kitten_genus1.off", "maxplanck": "maxplanck_closed.obj",
               "screwdriver": "screwdriver.ply", "demosthenes": "demosthenes_bust.obj", "bunny": "bunny_zipper.ply"}
WIDE_RADII = (0.05, 0.10)


def far_seeds(path: Path, k: int) -> list[int]:
    """``k`` vertices of the cleaned mesh (``cut_case``'s numbering) by farthest-point
    sampling on the Dijkstra distance, from the border (vertex 0 on a closed mesh)."""
    from scipy.sparse.csgraph import dijkstra

    from dde.topology import boundary_loops
    from stages import cleanup, load

    cfg = bo._compose([f"input={path}", "charts=per_hole"])
    st = cleanup.run(load.run(None, cfg.get("load"), path=str(path)), cfg.cleanup)
    G = bo._edge_graph(st.V, st.F)
    loops = boundary_loops(st.F, st.V.shape[0])
    border = np.unique(np.concatenate([L.vertices for L in loops])) if loops else np.array([0])
    d = dijkstra(G, indices=border, min_only=True)
    d[~np.isfinite(d)] = -1.0
    seeds = []
    for _ in range(k):
        seeds.append(int(np.argmax(d)))
        d = np.minimum(d, dijkstra(G, indices=[seeds[-1]]))
    return seeds


def wide_cases():
    """``(name, make)`` pairs of the --wide holes; ``make()`` raises ``ValueError`` when the
    cut is not a disc with one simple loop (the case is then reported as skipped)."""
    for m, f in WIDE_MESHES.items():
        seeds = far_seeds(bo.SHARED / f, 3)[1:]
        for r in WIDE_RADII:
            for i, seed in enumerate(seeds, start=1):
                name = f"{m}_{int(round(100 * r))}_s{i}"
                yield name, (lambda name=name, f=f, r=r, seed=seed: bo.cut_case(name, bo.SHARED / f, r, seed=seed))


# ---------------------------------------------------------------------------- distances
def closest_points_on_triangles(P, A, B, C):
    """Closest point to ``P[i]`` on triangle ``(A[i], B[i], C[i])`` (Ericson, Real-Time
    Collision Detection, §5.1.5), vectorized; all arrays ``(N, 3)``."""
    ab, ac, ap = B - A, C - A, P - A
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = P - B
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = P - C
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        v = vb / den
        w = vc / den
        out = A + v[:, None] * ab + w[:, None] * ac  # interior
        # edge regions
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    out[m] = A[m] + t_ab[m, None] * ab[m]
    m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    out[m] = A[m] + t_ac[m, None] * ac[m]
    m = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
    out[m] = B[m] + t_bc[m, None] * (C[m] - B[m])
    # vertex regions (tested last, they take precedence)
    m = (d6 >= 0) & (d5 <= d6)
    out[m] = C[m]
    m = (d3 >= 0) & (d4 <= d3)
    out[m] = B[m]
    m = (d1 <= 0) & (d2 <= 0)
    out[m] = A[m]
    return out


def sample_triangles(V, F, n: int = 8):
    """Points on a barycentric grid of ``n`` subdivisions per edge of every triangle,
    ``(m × (n+1)(n+2)/2, 3)``, and the triangle of each point."""
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = i + j <= n
    b = np.c_[i[keep], j[keep], n - i[keep] - j[keep]] / n  # (s, 3)
    q = V[F]  # (m, 3, 3)
    pts = np.einsum("sk,mkc->msc", b, q).reshape(-1, 3)
    tri = np.repeat(np.arange(F.shape[0]), b.shape[0])
    return pts, tri


def distances_to_mesh(P, V, F, *, samples: int = 8, candidates: int = 8):
    """Distance from every point of ``P`` to the triangle mesh ``(V, F)``: the exact
    point-to-triangle distance to the triangles of the ``candidates`` nearest samples
    of the mesh (an upper bound of the true distance)."""
    from scipy.spatial import cKDTree

    S, tri = sample_triangles(V, F, samples)
    _, idx = cKDTree(S).query(P, k=candidates)
    best = np.full(P.shape[0], np.inf)
    for c in range(candidates):  # a handful of candidates per point
        t = F[tri[idx[:, c]]]
        cp = closest_points_on_triangles(P, V[t[:, 0]], V[t[:, 1]], V[t[:, 2]])
        best = np.minimum(best, np.linalg.norm(P - cp, axis=1))
    return best


def hausdorff(VA, FA, VB, FB, *, samples: int = 8) -> dict:
    """Symmetric Hausdorff distance between two triangle meshes, with the one-sided
    maxima and the mean distance, in mesh units."""
    PA, _ = sample_triangles(VA, FA, samples)
    PB, _ = sample_triangles(VB, FB, samples)
    dab = distances_to_mesh(PA, VB, FB, samples=samples)
    dba = distances_to_mesh(PB, VA, FA, samples=samples)
    return {"hausdorff": float(max(dab.max(), dba.max())), "a_to_b": float(dab.max()),
            "b_to_a": float(dba.max()), "mean": float(0.5 * (dab.mean() + dba.mean()))}


# ---------------------------------------------------------------------------- fills
def fill_patch(case: "bo.Case", UV, area_scale: float, weighting: str, method: str = "newton",
               initial_guess: str | None = None) -> dict:
    """Fill the case's hole: steps 3-4 and the initial guess by
    :func:`dde.fill.fill_holes_in_chart` (zero optimizer iterations), then
    :func:`dde.optimize.minimize_mes` on its local system to relative gradient 1e-8.
    (Calling the optimizer directly keeps a fill whose triangles degenerate, so that it
    can be measured; the pipeline would refuse it.)

    Returns the new triangles as a mesh ``(V, F)``, the initial guess ``V0`` on the same
    faces, the optimizer's result and the smallest angle of the new triangles.
    """
    from dde.optimize import Convergence, minimize_mes

    sysm = bo.local_system(case, UV, area_scale=area_scale, weighting=weighting, initial_guess=initial_guess)
    conv = Convergence(rel_decrease=bo.REL_DECREASE, rel_gradient=bo.REL_GRADIENT,
                       max_iterations=bo.CAPS[method])
    res = minimize_mes(sysm.X0, sysm.UV, sysm.F, sysm.free, method=method, weighting=weighting,
                       convergence=conv, dof=bo.RUN["dof"], backend=bo.RUN["backend"])
    nl = int((~sysm.free).sum())
    return _patch(case, sysm.fill.faces, res.X[nl:], sysm.X0[nl:], res)


def _patch(case: "bo.Case", faces: np.ndarray, X: np.ndarray, X0: np.ndarray, opt, **extra) -> dict:
    """The new triangles ``faces`` (chart ids, new vertices after the chart's) as a mesh
    of their own, with the new vertices at ``X`` (``V``) and at their initial guess ``X0``
    (``V0``), ``opt`` the minimization reported, the smallest angle and the optimizer's
    largest move."""
    from dde.metrics import triangle_min_angles

    V = np.vstack([case.V, X])
    V0 = np.vstack([case.V, X0])
    used = np.unique(faces)
    m = np.full(V.shape[0], -1, dtype=np.int64)
    m[used] = np.arange(used.size)
    F = m[faces]
    move = np.linalg.norm(X - X0, axis=1)
    return {"V": V[used], "V0": V0[used], "F": F, "free": int(X.shape[0]), "opt": opt,
            "min_angle_deg": float(triangle_min_angles(V[used], F).min()),
            "move": float(move.max()) if move.size else 0.0, **extra}


def pipeline_patch(case: "bo.Case", UV, area_scale: float, overrides=()) -> dict:
    """Fill the case's hole as the pipeline does: :func:`dde.fill.fill_holes_in_chart` with
    the pipeline's fill options (``pipeline.yaml`` composed with ``overrides``, as
    ``stages.dde.fill_options`` makes them), ``area_scale`` replaced: steps 3-5, step 6
    and, when on, the inner fairness of §2.4, each minimization on the pipeline's
    convergence test.  Same keys as :func:`fill_patch` (``opt`` the last minimization;
    ``V0`` the initial guess on the final triangulation).  Raises when the hole is not
    filled by DDE (a last resort would not be a refinement of anything)."""
    import dataclasses

    from dde.fill import HoleFill, fill_holes_in_chart
    from stages.api import compose_config
    from stages.dde import fill_options

    cfg = compose_config([f"optimize.dof={bo.RUN['dof']}"] + list(overrides))
    opts = dataclasses.replace(fill_options(cfg), area_scale=float(area_scale))
    _, res = fill_holes_in_chart(case.V, case.F, [case.loop], UV=UV, options=opts,
                                 vertex_ids=case.vertex_ids, existing_edges=case.existing_edges)
    hf = res[0]
    if not isinstance(hf, HoleFill) or hf.optimizer is None or hf.parameterization in LAST_RESORT_KINDS:
        raise RuntimeError(f"{case.name}: the pipeline's fill at area_scale {area_scale:g} did not fill the hole "
                           f"by DDE: {getattr(hf, 'reason', None) or getattr(hf, 'fallback', None)}")
    opt = _Summary(hf.refinements[-1]) if hf.refinements else hf.optimizer
    return _patch(case, hf.faces, hf.points, hf.initial_points, opt,
                  steps=["steps 3-5"] + [r["step"] for r in hf.refinements])


LAST_RESORT_KINDS = ("dihedral_patch", "centroid_fan")


class _Summary:
    """The fields of an ``OptimizeResult`` this bench reads, from a refinement's summary dict."""

    def __init__(self, d: dict):
        self.iterations, self.converged = int(d["iterations"]), bool(d["converged"])
        self.stop_reason = d["stop_reason"]
        self.gradient_initial, self.gradient_final = d["gradient_initial"], d["gradient_final"]
        self.energy_initial, self.energy_final = d["energy_initial"], d["energy_final"]


def removed_surface(case: "bo.Case"):
    """The faces cut out of the scan (a cut case), scaled like the chart."""
    r = case.removed
    if not r:
        return None
    V, F, kept = r["original_V"], r["original_F"], r["kept_ids"]
    keep = np.zeros(V.shape[0], dtype=bool)
    keep[kept] = True
    # faces that are not in the cut mesh: at least one vertex removed, or removed as an island
    inside = ~keep[F].all(axis=1)
    return case.scale * V, F[inside]


def bench_case(case: "bo.Case", scales, samples: int, pipeline_only: bool = False) -> dict:
    from dde.parameterize import lscm

    UV = lscm(case.V, case.F)
    rec = {"case": case.name, "source": case.source, "how": case.how, "diag": case.diag,
           "area_scales": list(scales), "weightings": {}}
    gt = removed_surface(case)
    # the two weightings from the pipeline's initial guess, and the default weighting from the
    # harmonic guess (C0 at the rim: the start the pipeline used before, for comparison)
    rows = [] if pipeline_only else [(w, lambda s, w=w: fill_patch(case, UV, s, w)) for w in WEIGHTINGS]
    if not pipeline_only:
        rows.append((HARMONIC_ROW, lambda s: fill_patch(case, UV, s, "consistent", initial_guess="harmonic")))
    rows += [(label, lambda s, o=o: pipeline_patch(case, UV, s, o)) for label, o in PIPELINE_ROWS.items()]
    for label, fill in rows:
        t0 = time.perf_counter()
        a, b = (fill(s) for s in scales)
        h = hausdorff(a["V"], a["F"], b["V"], b["F"], samples=samples)
        h0 = hausdorff(a["V0"], a["F"], b["V0"], b["F"], samples=samples)
        wr = {
            "new_vertices": [x["free"] for x in (a, b)],
            "new_faces": [int(x["F"].shape[0]) for x in (a, b)],
            "newton": [{"iterations": x["opt"].iterations, "converged": bool(x["opt"].converged),
                        "stop_reason": x["opt"].stop_reason,
                        "rel_gradient": x["opt"].gradient_final / max(x["opt"].gradient_initial, 1e-300),
                        "energy_initial": x["opt"].energy_initial, "energy_final": x["opt"].energy_final}
                       for x in (a, b)],
            "min_angle_deg": [x["min_angle_deg"] for x in (a, b)],
            "steps": a.get("steps", ["steps 3-5 (optimizer only)"]),
            "hausdorff_pct": 100 * h["hausdorff"] / case.diag,
            "one_sided_pct": [100 * h["a_to_b"] / case.diag, 100 * h["b_to_a"] / case.diag],
            "mean_pct": 100 * h["mean"] / case.diag,
            "guess_hausdorff_pct": 100 * h0["hausdorff"] / case.diag,
            "max_move_pct": [100 * x["move"] / case.diag for x in (a, b)],
            "seconds": 0.0,
        }
        if gt is not None:
            wr["to_removed_surface_pct"] = [100 * hausdorff(x["V"], x["F"], gt[0], gt[1], samples=samples)["hausdorff"]
                                            / case.diag for x in (a, b)]
        wr["seconds"] = time.perf_counter() - t0
        wr["meets_target"] = bool(wr["hausdorff_pct"] < TARGET_PERCENT)
        rec["weightings"][label] = wr
    return rec


def markdown(recs, meta) -> str:
    s0, s1 = meta["scales"]
    lines = ["# Mesh independence of the fill: coarse vs refined patch", "",
             f"Produced by `{meta['command']}` on {meta['platform']}, {meta['date']}.  Each hole is filled "
             f"with area_scale {s0:g} and {s1:g} (Newton to relative gradient 1e-8); distances are "
             f"symmetric Hausdorff, point-to-triangle, in % of the bounding-box diagonal.  Target < {TARGET_PERCENT:g} %.",
             "", "| case | weighting | new vertices (coarse / fine) | Newton iters (conv.) | Hausdorff coarse-fine | "
             "mean distance | initial guesses' Hausdorff | max optimizer move | fill to removed surface (coarse / fine) | "
             "min angle of new triangles (coarse / fine) | target met |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in recs:
        for w, x in r["weightings"].items():
            nw = " / ".join(f"{n['iterations']}{'' if n['converged'] else '*'}" for n in x["newton"])
            gt = " / ".join(f"{v:.3f} %" for v in x["to_removed_surface_pct"]) if "to_removed_surface_pct" in x else "n/a"
            lines.append(f"| {r['case']} | {w} | {x['new_vertices'][0]:,} / {x['new_vertices'][1]:,} | {nw} | "
                         f"**{x['hausdorff_pct']:.4f} %** | {x['mean_pct']:.3f} % | {x['guess_hausdorff_pct']:.3f} % | "
                         f"{max(x['max_move_pct']):.2f} % | {gt} | "
                         + " / ".join(f"{v:.2g}°" for v in x["min_angle_deg"])
                         + f" | {'yes' if x['meets_target'] else '**no**'} |")
    lines += ["", "`*`: Newton did not reach the relative gradient 1e-8 (cap 50 iterations).  \"max optimizer move\": the largest "
              "distance between a new vertex and its initial guess (the size of what the "
              "optimizer changes; the mesh dependence should be small next to it).", "", "Cases:", ""]
    for r in recs:
        lines.append(f"- **{r['case']}** (`{r['source']}`): {r['how']}.")
    for sk in meta.get("skipped", []):
        lines.append(f"- skipped, {sk}")
    lines += ["", "## Notes", "",
              "- Charts are scaled to a bounding-box diagonal of 100 (see `bench_optimizers.NORMALIZED_DIAG`: "
              "Triangle does not parse `a8.26e-05`, so unscaled small target areas are not refined at all).",
              "- Rows `paper`, `consistent` and `consistent, harmonic start`: steps 3-5 only, the optimizer "
              "called directly on the fill's local system (Newton to relative gradient 1e-8), so a fill whose "
              "triangles degenerate is measured instead of refused (the current `dde.fill` rejects min angles "
              "below `min_new_angle_deg`).",
              "- Rows `pipeline: ...`: the pipeline's whole fill (`dde.fill.fill_holes_in_chart` with the options "
              "of `pipeline.yaml`, only `area_scale` changed): steps 3-5, step 6 (skinny-triangle removal, then "
              "one re-minimization) and, in the `+ §2.4` row, inner fairness (the new triangulation smoothed in "
              "parameter space, the vertices slid along the surface to it, MES minimized again), every "
              "minimization on the pipeline's convergence test; the Newton columns are the last minimization's.",
              "- \"fill to removed surface\": Hausdorff distance to the faces that were cut out (cut holes "
              "only); it is the error against the scan, for scale.",
              "", "## Recommendation", "", meta["recommendation"], ""]
    return "\n".join(lines)


def recommend(recs) -> str:
    text = _recommend_weighting(recs)
    rows = [lb for lb in PIPELINE_ROWS if all(lb in r["weightings"] for r in recs)]
    named = [r for r in recs if r["case"] in CASES]
    if rows and named:
        worst = {lb: max(r["weightings"][lb]["hausdorff_pct"] for r in named) for lb in rows}
        per = "; ".join(f"`{lb}` worst {worst[lb]:.4f} % ("
                        + ", ".join(f"{r['case']} {r['weightings'][lb]['hausdorff_pct']:.4f} %" for r in named) + ")"
                        for lb in rows)
        met = [lb for lb in rows if worst[lb] < TARGET_PERCENT]
        text += (f"\n\nThe pipeline's whole fill on these holes: {per}.  "
                 + (f"Within the {TARGET_PERCENT:g} % bound on every one: " + ", ".join(f"`{lb}`" for lb in met) + "."
                    if met else f"No pipeline row is within the {TARGET_PERCENT:g} % bound on every one."))
    if rows and len(recs) > len(named):
        per = "; ".join(f"`{lb}` within the bound on {sum(r['weightings'][lb]['meets_target'] for r in recs)} "
                        f"of {len(recs)}, median {np.median([r['weightings'][lb]['hausdorff_pct'] for r in recs]):.3f} %, "
                        f"worst {max(r['weightings'][lb]['hausdorff_pct'] for r in recs):.3f} % "
                        f"({max(recs, key=lambda r: r['weightings'][lb]['hausdorff_pct'])['case']})"
                        for lb in rows)
        text += (f"\n\nWith the {len(recs) - len(named)} holes of `--wide` and `--scan` ({len(recs)} in all): "
                 f"{per}.")
    return text


def _recommend_weighting(recs) -> str:
    recs = [r for r in recs if all(w in r["weightings"] for w in WEIGHTINGS)]
    worst = {w: max(r["weightings"][w]["hausdorff_pct"] for r in recs) for w in WEIGHTINGS}
    ok = [w for w in WEIGHTINGS if worst[w] < TARGET_PERCENT]
    txt = ", ".join(f"`{w}` worst {worst[w]:.3f} %" for w in WEIGHTINGS)
    if ok == ["consistent"]:
        return (f"Over these holes: {txt}.  Only `consistent` meets the {TARGET_PERCENT:g} % bound: make it "
                "the default weighting (keep `paper` selectable, as the energy printed in §2.3).")
    if ok == ["paper"]:
        return f"Over these holes: {txt}.  Only `paper` meets the bound: keep it the default."
    if len(ok) == 2:
        better = min(worst, key=worst.get)
        return (f"Over these holes: {txt}.  Both meet the bound; `{better}` is the less mesh-dependent.")
    better = min(worst, key=worst.get)
    per = "; ".join(f"{r['case']}: paper {r['weightings']['paper']['hausdorff_pct']:.3f} %, consistent "
                    f"{r['weightings']['consistent']['hausdorff_pct']:.3f} %" for r in recs)
    conv = sum(not n["converged"] for r in recs for w in WEIGHTINGS for n in r["weightings"][w]["newton"])
    text = (f"Over these holes: {txt} ({per}).  Neither meets the bound.  `{better}` has the smaller "
            f"worst case, so it is the better default on these numbers; {conv} of the "
            f"{2 * len(WEIGHTINGS) * len(recs)} fills did not converge.")
    if all(HARMONIC_ROW in r["weightings"] for r in recs):
        hw = max(r["weightings"][HARMONIC_ROW]["hausdorff_pct"] for r in recs)
        text += (f"  From the harmonic guess `consistent` has a worst case of {hw:.3f} % "
                 f"against {worst['consistent']:.3f} % from the pipeline's biharmonic one: the start "
                 "matters more than the weighting, since the fill moves along the start's normals.")
    return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--cases", nargs="*", default=None, choices=list(CASES),
                    help="the shared-data holes (default: all of them, or none with --scan)")
    ap.add_argument("--scan", nargs="+", default=[], metavar="PATH",
                    help="more columns from any mesh file (or pymeshlab:<sample>): its largest natural hole "
                         "that fills, or a 5 %% cut disc when it has none")
    ap.add_argument("--wide", action="store_true",
                    help="also the pipeline rows on 24 more cut holes (5 %% and 10 %%, two seeds, every shared mesh)")
    ap.add_argument("--scales", nargs=2, type=float, default=[1.0, 0.25], metavar=("COARSE", "FINE"),
                    help="the two FillOptions.area_scale values (default 1 0.25)")
    ap.add_argument("--samples", type=int, default=8, help="barycentric subdivisions per triangle edge (default 8)")
    ap.add_argument("--dof", default=bo.RUN["dof"], choices=("normal", "xyz"),
                    help="free variables: normal displacements (the pipeline's default) or xyz (the paper)")
    ap.add_argument("--out", default=None,
                    help="folder for mesh_independence.{md,json} (default: benchmarks/, or "
                         "outputs/bench_mesh_independence with --scan alone)")
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite mesh_independence.md from the .json in --out, without running")
    args = ap.parse_args(argv)
    bo.RUN["dof"] = args.dof
    if args.cases is None:
        args.cases = [] if args.scan else list(CASES)
    if args.out is None:
        args.out = str(ROOT / ("benchmarks" if args.cases or args.wide or not args.scan
                               else "outputs/bench_mesh_independence"))
    if args.report_only:
        d = json.loads((Path(args.out) / "mesh_independence.json").read_text())
        d["meta"]["recommendation"] = recommend(d["cases"])
        (Path(args.out) / "mesh_independence.md").write_text(markdown(d["cases"], d["meta"]))
        return 0
    if (args.cases or args.wide) and not bo.SHARED.exists():
        print(f"{bo.SHARED} is not available (run --scan columns only, or set DDE_SHARED_DATA)", file=sys.stderr)
        return 2
    missing = [x for x in args.scan if not bo.resolve_mesh_path(x).is_file()]
    if missing:
        print(f"{missing[0]}: no such file", file=sys.stderr)
        return 2
    recs = []
    for name in args.cases:  # one iteration per case
        case = CASES[name]()
        print(f"[{name}] {case.how}", flush=True)
        recs.append(bench_case(case, args.scales, args.samples))
    from dde.errors import DDEError

    skipped = []
    for name, make in (wide_cases() if args.wide else ()):
        try:
            case = make()
        except ValueError as exc:  # not a disc with one simple loop at this seed
            skipped.append(f"{name}: {exc}")
            print(f"[{name}] skipped: {exc}", flush=True)
            continue
        print(f"[{name}] {case.how}", flush=True)
        try:
            recs.append(bench_case(case, args.scales, args.samples, pipeline_only=True))
        except (DDEError, RuntimeError) as exc:  # the chart's LSCM flips, or a level is not a DDE fill
            skipped.append(f"{name} ({case.how}): {type(exc).__name__}: {exc}")
            print(f"[{name}] skipped: {exc}", flush=True)
    for path in args.scan:  # a column per scan: its candidate holes in turn until one fills at both levels
        try:
            makers = bo.scan_candidates(path)
        except DDEError as exc:  # the file cannot be read or cleaned
            skipped.append(f"{path}: cannot be read: {exc}")
            print(f"[{path}] skipped: {skipped[-1]}"[:800], flush=True)
            continue
        rec, errors = bo.first_measured(makers, lambda case: bench_case(case, args.scales, args.samples),
                                        (ValueError, bo.FillFailed, DDEError, RuntimeError))
        whys = [f"{type(e).__name__}: {e}" for e in errors]
        if rec is not None:
            recs.append(rec)
        else:
            skipped.append(f"{path}: no hole of it could be filled at both levels ({len(whys)} tried; last: "
                           f"{whys[-1] if whys else '-'})")
            print(f"[{path}] skipped: {skipped[-1]}"[:800], flush=True)
    if not recs:
        print("no case to run" + (f" ({'; '.join(skipped)})" if skipped else ""), file=sys.stderr)
        return 1
    meta = {"command": "python scripts/bench_mesh_independence.py " + " ".join(argv if argv is not None else sys.argv[1:]),
            "platform": platform.platform(), "cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M"),
            "scales": args.scales, "samples": args.samples, "target_percent": TARGET_PERCENT,
            "recommendation": recommend(recs), "skipped": skipped}
    md = markdown(recs, meta)
    print()
    print(md)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "mesh_independence.md").write_text(md)
    (out / "mesh_independence.json").write_text(json.dumps({"meta": meta, "cases": recs}, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
