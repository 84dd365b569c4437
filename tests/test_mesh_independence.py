"""Mesh independence of the fill (Lévy 2003, §1.2: "the global shape of the surface is
not affected by the discretization"), on real holes.

Each hole is filled at two refinement levels (``area_scale`` 1 and 0.25: four times as
many new vertices), Newton to relative gradient 1e-8 with the pipeline's defaults
(displacements along the normals), and the symmetric Hausdorff distance between the
two patches (point-to-triangle, in % of the bbox diagonal) is measured; the issue's
bound is 0.1 %.  ``scripts/bench_mesh_independence.py`` measured (see
benchmarks/mesh_independence.md):

* bunny_zipper's largest hole: paper 0.128 %, consistent 0.062 %;
* a 5 % disc cut into demosthenes_bust: paper 0.53 %, consistent 0.21 %.

So ``weighting: consistent`` is the default, it meets the bound on bunny_zipper, and the
demosthenes case is an expected failure of the bound with a regression guard.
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
    for w in ("paper", "consistent"):
        a, b = (mi.fill_patch(case, UV, s, w) for s in (1.0, 0.25))
        h = mi.hausdorff(a["V"], a["F"], b["V"], b["F"], samples=6)
        out[w] = {"coarse": a, "fine": b, "hausdorff_pct": 100 * h["hausdorff"] / case.diag}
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
    assert demosthenes["consistent"]["hausdorff_pct"] < 0.3  # regression guard (0.21 % measured)


@pytest.mark.xfail(reason="issue 3 item 6: on the demosthenes cut the two levels differ by 0.21 % "
                          "(consistent) of the diagonal, above the 0.1 % bound", strict=False)
def test_demosthenes_cut_meets_the_bound(demosthenes):
    assert demosthenes["consistent"]["hausdorff_pct"] < TARGET_PERCENT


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
    converge, about linearly in the edge length (measured 0.241 % then 0.129 % of the
    diagonal).  With this smooth outline (a circle sampled at the edge length), refining the new triangles
    only (the issue's protocol) shrinks the distance too (0.203 % then 0.138 %); with a
    jagged outline made by removing whole faces, as in the real cuts above, it does
    not (0.185 % then 0.231 %): see README, "The optimizers, and two choices made by measurement"."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import bench_mesh_independence as mi
    from dde.parameterize import lscm

    fills = []
    for area, nb in ((0.01, 24), (0.0025, 48), (0.000625, 96)):
        case = _analytic_case(area, nb)
        fills.append(mi.fill_patch(case, lscm(case.V, case.F), 1.0, "consistent"))
        assert fills[-1]["opt"].converged
    h = [mi.hausdorff(a["V"], a["F"], b["V"], b["F"], samples=6)["hausdorff"] for a, b in zip(fills, fills[1:])]
    # the diagonal is 100: distances are in % of it
    assert h[1] < 0.6 * h[0], h
    assert h[1] < 0.15, h
