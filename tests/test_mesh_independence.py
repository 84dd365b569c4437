"""Mesh independence of the fill (Lévy 2003, §1.2: "the global shape of the surface is
not affected by the discretization"), on real holes.

Each hole is filled at two refinement levels (``area_scale`` 1 and 0.25: four times as
many new vertices), Newton to relative gradient 1e-8 with the pipeline's defaults
(displacements along the normals of the biharmonic initial guess), and the symmetric
Hausdorff distance between the two patches (point-to-triangle, in % of the bbox
diagonal) is measured; the issue's bound is 0.1 %.  ``scripts/bench_mesh_independence.py``
measured (see benchmarks/mesh_independence.md):

* bunny_zipper's largest hole: paper 0.100 %, consistent 0.054 % (0.062 % from the
  harmonic guess);
* a 5 % disc cut into demosthenes_bust: paper 0.155 %, consistent 0.128 % (0.214 % from
  the harmonic guess, which did not converge under further refinement: 0.265 % between
  the next two levels, against 0.070 % from the biharmonic guess).

So ``weighting: consistent`` and ``initial_guess: biharmonic`` are the defaults.  Steps
3-5 alone meet the bound on bunny_zipper, not on the demosthenes cut (met between the next
two levels).  The pipeline's whole fill, with step 6 and the inner fairness of §2.4 (on
by default), meets it on both: 0.051 % and 0.0987 % (:func:`test_the_pipelines_fill_meets_the_bound`).
"""
from __future__ import annotations

import sys

import pytest

from conftest import ROOT, shared

TARGET_PERCENT = 0.1


def _measure(case):
    sys.path.insert(0, str(ROOT / "scripts"))
    import bench_mesh_independence as mi
    from dde.parameterize import lscm

    UV = lscm(case.V, case.F)
    out = {}
    for label, w, guess in (("paper", "paper", None), ("consistent", "consistent", None),
                            ("harmonic start", "consistent", "harmonic")):
        a, b = (mi.fill_patch(case, UV, s, w, initial_guess=guess) for s in (1.0, 0.25))
        h = mi.hausdorff(a["V"], a["F"], b["V"], b["F"], samples=6)
        out[label] = {"coarse": a, "fine": b, "hausdorff_pct": 100 * h["hausdorff"] / case.diag}
    return out


@pytest.fixture(scope="module")
def bunny():
    shared("bunny_zipper.ply")
    sys.path.insert(0, str(ROOT / "scripts"))
    import bench_optimizers as bo
    return _measure(bo.natural_hole_case("bunny_zipper", bo.SHARED / "bunny_zipper.ply"))


@pytest.fixture(scope="module")
def demosthenes():
    path = shared("demosthenes_bust.obj")
    sys.path.insert(0, str(ROOT / "scripts"))
    import bench_optimizers as bo
    return _measure(bo.cut_case("demosthenes_5", path, 0.05))


def test_both_levels_converge_and_really_refine(bunny, demosthenes):
    for res in (bunny, demosthenes):
        for p in res.values():
            assert p["fine"]["free"] > 3 * p["coarse"]["free"]
            for x in (p["coarse"], p["fine"]):
                assert x["opt"].converged and x["opt"].energy_final < x["opt"].energy_initial


def test_bunny_hole_meets_the_bound_with_the_default_weighting(bunny):
    assert bunny["consistent"]["hausdorff_pct"] < TARGET_PERCENT


def test_consistent_weighting_is_less_mesh_dependent(bunny, demosthenes):
    """The reason for the default: the paper's 1/(A+A') weight grows like 1/h² where the
    new triangles shrink next to the old ones, and biases the fill."""
    for res in (bunny, demosthenes):
        assert res["consistent"]["hausdorff_pct"] < res["paper"]["hausdorff_pct"]
    assert demosthenes["consistent"]["hausdorff_pct"] < 0.16  # regression guard (0.128 % measured)


def test_the_biharmonic_start_is_less_mesh_dependent_than_the_harmonic_one(bunny, demosthenes):
    """The reason for ``initial_guess: biharmonic``: the fill moves along the normals of its
    start, and a harmonic start (C⁰ at the rim) is a membrane that the optimizer must bend
    a long way (0.87 % of the diagonal on the bust) along normals that differ between the
    levels; from the thin-plate start it moves 0.13 %."""
    for res in (bunny, demosthenes):
        assert res["consistent"]["hausdorff_pct"] < res["harmonic start"]["hausdorff_pct"]
    assert demosthenes["consistent"]["hausdorff_pct"] < 0.75 * demosthenes["harmonic start"]["hausdorff_pct"]
    for lv in ("coarse", "fine"):
        assert demosthenes["consistent"][lv]["move"] < 0.4 * demosthenes["harmonic start"][lv]["move"]


@pytest.fixture(scope="module")
def pipeline_fills(bunny, demosthenes):
    """The pipeline's whole fill (steps 3-6, then §2.4 when on) of the two holes at the two
    levels, §2.4 off and on: Hausdorff in % of the diagonal, with the bench's sampling."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import bench_mesh_independence as mi
    import bench_optimizers as bo
    from dde.parameterize import lscm

    cases = {"bunny": bo.natural_hole_case("bunny_zipper", bo.SHARED / "bunny_zipper.ply"),
             "demosthenes": bo.cut_case("demosthenes_5", bo.SHARED / "demosthenes_bust.obj", 0.05)}
    out = {}
    for name, case in cases.items():
        UV = lscm(case.V, case.F)
        for on in (False, True):
            a, b = (mi.pipeline_patch(case, UV, s, (f"fill.inner_fairness={str(on).lower()}",)) for s in (1.0, 0.25))
            assert b["free"] > 3 * a["free"]
            h = mi.hausdorff(a["V"], a["F"], b["V"], b["F"], samples=8)
            out[name, on] = 100 * h["hausdorff"] / case.diag
    return out


def test_the_pipelines_fill_meets_the_bound(pipeline_fills):
    """Issue 3 item 6 with the pipeline's defaults, inner fairness (§2.4) on: measured
    bunny_zipper 0.051 %, demosthenes 5 % cut 0.0987 % (0.063 % and 0.128 % without §2.4,
    whose smoothed triangulations are more regular: step 5's minimum on a Delaunay
    refinement depends on where Triangle put its points)."""
    from stages.api import compose_config

    assert compose_config().fill.inner_fairness is True  # the pipeline's default
    for name in ("bunny", "demosthenes"):
        assert pipeline_fills[name, True] < TARGET_PERCENT, pipeline_fills
        assert pipeline_fills[name, True] < pipeline_fills[name, False], pipeline_fills


def test_demosthenes_fills_converge_under_refinement():
    """One level further (area ×1/16, 2,123 new vertices) the fills of the bust's 5 % cut
    get closer: 0.128 % between ×1 and ×1/4, 0.070 % between ×1/4 and ×1/16, under the
    bound (from the harmonic guess: 0.214 % then 0.265 %, no convergence)."""
    path = shared("demosthenes_bust.obj")
    sys.path.insert(0, str(ROOT / "scripts"))
    import bench_mesh_independence as mi
    import bench_optimizers as bo
    from dde.parameterize import lscm

    case = bo.cut_case("demosthenes_5", path, 0.05)
    UV = lscm(case.V, case.F)
    f = [mi.fill_patch(case, UV, s, "consistent") for s in (1.0, 0.25, 0.0625)]
    assert all(x["opt"].converged for x in f) and f[2]["free"] > 15 * f[0]["free"]
    h = [100 * mi.hausdorff(a["V"], a["F"], b["V"], b["F"], samples=6)["hausdorff"] / case.diag
         for a, b in zip(f, f[1:])]
    assert h[1] < 0.7 * h[0], h
    assert h[1] < TARGET_PERCENT, h


# ------------------------------------------------------------ uniform refinement (oracle)
def _analytic_case(max_area: float, outline_points: int):
    """A square of side 2 triangulated by Triangle to ``max_area`` (parameter units)
    with a circular hole of radius 0.45 sampled by ``outline_points`` points, lifted by a
    smooth height field of amplitude 1 (curvature comparable to the hole's size), scaled
    to a diagonal of 100 as the bench's charts are."""
    import numpy as np
    import triangle

    sys.path.insert(0, str(ROOT / "scripts"))
    import bench_optimizers as bo
    from dde.topology import boundary_loops

    th = np.linspace(0.0, 2.0 * np.pi, outline_points, endpoint=False)
    c = np.array([0.1, 0.05])
    circle = c + 0.45 * np.c_[np.cos(th), np.sin(th)]
    pts = np.vstack([[[-1, -1], [1, -1], [1, 1], [-1, 1]], circle])
    ring = 4 + np.arange(outline_points)
    seg = np.vstack([[[0, 1], [1, 2], [2, 3], [3, 0]], np.c_[ring, np.roll(ring, -1)]])
    t = triangle.triangulate({"vertices": pts, "segments": seg, "holes": [c]}, f"pq30a{max_area}Q")
    P, F = t["vertices"], t["triangles"].astype(np.int64)
    V = np.c_[P, np.sin(2 * P[:, 0] + 0.3) * np.cos(1.5 * P[:, 1]) + 0.2 * P[:, 0] ** 2]
    loop = min(boundary_loops(F, V.shape[0]), key=lambda L: np.linalg.norm(P[L.vertices] - c, axis=1).mean())
    s = 100.0 / float(np.linalg.norm(V.max(0) - V.min(0)))
    return bo.Case(name=f"analytic_a{max_area:g}", source="analytic", how="", V=s * V, F=F,
                   loop=loop.vertices, diag=100.0)


def test_fill_converges_when_the_whole_surface_is_refined():
    """§1.2's claim in the setting where it can hold: refining the surface around the
    hole with the fill (area target and outline sampling halved in edge length per
    level, the old triangles resampled from the smooth surface) makes the fills
    converge.  From the pipeline's biharmonic start: 0.239 % then 0.178 % of the
    diagonal (0.104 % at the next level), and the optimizer's largest move shrinks
    (0.27, 0.23, 0.16 %: the thin-plate start and the MES minimum converge to each other);
    from the harmonic start, about linearly in the edge length (0.241 % then 0.129 %),
    the optimizer moving 2.6-2.7 % at every level.  With a jagged outline made by removing
    whole faces, as in the real cuts above, and the harmonic start, refining the new
    triangles only does not converge (0.185 % then 0.231 %): see README, "The optimizers,
    and two choices made by measurement"."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import bench_mesh_independence as mi
    from dde.parameterize import lscm

    levels = [_analytic_case(area, nb) for area, nb in ((0.01, 24), (0.0025, 48), (0.000625, 96))]
    for guess, ratio in (("biharmonic", 0.8), ("harmonic", 0.6)):
        fills = [mi.fill_patch(c, lscm(c.V, c.F), 1.0, "consistent", initial_guess=guess) for c in levels]
        assert all(f["opt"].converged for f in fills)
        h = [mi.hausdorff(a["V"], a["F"], b["V"], b["F"], samples=6)["hausdorff"] for a, b in zip(fills, fills[1:])]
        # the diagonal is 100: distances are in % of it
        assert h[1] < ratio * h[0], (guess, h)
        assert h[1] < 0.2, (guess, h)
        if guess == "biharmonic":
            assert fills[2]["move"] < 0.7 * fills[0]["move"], [f["move"] for f in fills]


def test_bench_mesh_independence_on_a_users_own_mesh(tmp_path, monkeypatch):
    """``--scan``: the benchmark ran on the shared holes only, so a user (or a checker)
    could not measure the claim on a mesh of theirs.  A column per file, its largest hole
    that fills at both levels (a 5 % cut disc for a closed mesh), without ../shared; a
    file that cannot be read is reported, and the others still run."""
    import json

    sys.path.insert(0, str(ROOT / "scripts"))
    import bench_mesh_independence as mi
    import bench_optimizers as bo

    monkeypatch.setattr(bo, "SHARED", tmp_path / "no_shared")
    bad = tmp_path / "bad.ply"
    bad.write_text("garbage\n")
    out = tmp_path / "out"
    assert mi.main(["--scan", "pymeshlab:bone.ply", str(bad), "--out", str(out)]) == 0
    d = json.loads((out / "mesh_independence.json").read_text())
    (rec,) = d["cases"]
    assert rec["case"] == "bone" and rec["how"].startswith("geodesic disc r = 5 %")
    for row in rec["weightings"].values():  # both levels filled, the finer one really finer
        assert row["new_vertices"][1] > 2 * row["new_vertices"][0] and row["hausdorff_pct"] > 0
    assert any(s.startswith(str(bad)) and "cannot be read" in s for s in d["meta"]["skipped"])
    assert mi.main(["--scan", str(bad), "--out", str(out)]) == 1  # nothing left to measure
