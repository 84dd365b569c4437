"""Tests of the automatic atlas (dde/atlas.py) and of filling and smoothing on closed and
higher-genus surfaces.

Oracles: every chart of the atlas is a topological disc with a flip-free map whose
distortion is bounded; the charts cover every face once; on a genus-1 scan, a closed
scan and a generated genus-2 surface, holes cut anywhere are filled and the output is
closed and edge-manifold; the energy of the atlas is continuous across seams (zero on a
plane cut into charts, equal to the single-chart energy when there is one chart).
"""
from __future__ import annotations

import numpy as np
import pytest
import triangle

from dde.atlas import atlas_energy, atlas_report, build_atlas
from dde.energy import MESEnergy
from dde.metrics import conformal_distortion
from dde.parameterize import signed_areas
from dde.topology import boundary_loops, is_edge_manifold, topology_summary
from conftest import compose, largest_part, shared


def genus2_plate(n_outer=48, n_hole=24, thickness=0.3):
    """A closed genus-2 surface: a rounded plate with two through-holes (top and bottom
    triangulated with Triangle, walls as quads)."""
    t = np.linspace(0, 2 * np.pi, n_outer, endpoint=False)
    outer = np.c_[2.0 * np.cos(t), 1.0 * np.sin(t)]
    s = np.linspace(0, 2 * np.pi, n_hole, endpoint=False)
    h1 = np.c_[-0.9 + 0.35 * np.cos(s), 0.35 * np.sin(s)]
    h2 = np.c_[0.9 + 0.35 * np.cos(s), 0.35 * np.sin(s)]
    P = np.vstack([outer, h1, h2])
    seg = lambda a, k: a + np.c_[np.arange(k), (np.arange(k) + 1) % k]
    S = np.vstack([seg(0, n_outer), seg(n_outer, n_hole), seg(n_outer + n_hole, n_hole)])
    T = triangle.triangulate({"vertices": P, "segments": S, "holes": np.array([[-0.9, 0], [0.9, 0]])}, "pqa0.01YQ")
    U, Ft = T["vertices"], T["triangles"].astype(np.int64)
    nt = len(U)
    V = np.vstack([np.c_[U, np.full(nt, thickness / 2)], np.c_[U, np.full(nt, -thickness / 2)]])
    F = [Ft, Ft[:, ::-1] + nt]
    for a, k in ((0, n_outer), (n_outer, n_hole), (n_outer + n_hole, n_hole)):  # walls
        i = a + np.arange(k)
        j = a + (np.arange(k) + 1) % k
        if a == 0:
            F += [np.c_[j, i, i + nt], np.c_[j, i + nt, j + nt]]
        else:
            F += [np.c_[i, j, j + nt], np.c_[i, j + nt, i + nt]]
    F = np.vstack(F)
    return V, F


def test_generated_surface_is_genus_two():
    V, F = genus2_plate()
    t = topology_summary(F, len(V))
    assert t.genus == 2 and t.boundary_loops == 0 and t.edge_manifold


@pytest.mark.parametrize("name", ["kitten_genus1.off", "maxplanck_closed.obj", "genus2"])
def test_atlas_cuts_any_surface_into_valid_disc_charts(name):
    if name == "genus2":
        V, F = genus2_plate()
    else:
        from stages.io import read_mesh
        V, F, _, _ = read_mesh(shared(name))
    at = build_atlas(V, F, target_chart_faces=1500, max_conformal_distortion=4.0)
    rep = atlas_report(at, float(np.linalg.norm(np.ptp(V, axis=0))))
    assert rep["charts"] >= 2 and rep["valid_charts"] == rep["charts"], rep["invalid"]
    assert np.all(at.labels >= 0) and np.bincount(at.labels).sum() == len(F)  # every face once
    for ch in at.charts:
        assert len(boundary_loops(ch.F, ch.vertices.size)) == 1  # a disc
        assert np.all(signed_areas(ch.UV, ch.F) > 0)  # flip-free
        assert ch.distortion_p95 <= 4.0
    assert rep["seam_length"] > 0


def test_atlas_energy_is_continuous_across_seams():
    n = 60
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    T = triangle.triangulate({"vertices": np.c_[np.cos(t), np.sin(t)],
                              "segments": np.c_[np.arange(n), (np.arange(n) + 1) % n]}, "pqa0.01Q")
    UV, F = T["vertices"], T["triangles"].astype(np.int64)
    V = np.c_[UV, 0.3 * np.sin(2 * UV[:, 0])]
    one = np.zeros(len(F), dtype=np.int64)
    en, seams = atlas_energy(V, F, one, UV[F])
    assert seams == 0
    assert en.value(V) == pytest.approx(MESEnergy.build(UV, F, weighting="consistent").value(V), rel=1e-12)
    two = (V[F].mean(axis=1)[:, 0] > 0).astype(np.int64)
    Vp = np.c_[UV, 0.2 * UV[:, 0] - 0.1 * UV[:, 1]]  # a plane: every edge's energy is 0
    en2, seams2 = atlas_energy(Vp, F, two, UV[F])
    assert seams2 > 0 and en2.value(Vp) < 1e-20
    en3, _ = atlas_energy(V, F, two, UV[F])  # on a curved surface, close to the one-chart energy
    assert en3.value(V) == pytest.approx(en.value(V), rel=0.05)


def _cut_holes(V, F, centres, radius):
    """Remove the faces within ``radius`` of each centre (holes), keep the largest part."""
    c = V[F].mean(axis=1)
    keep = np.ones(len(F), dtype=bool)
    for p in centres:
        keep &= np.linalg.norm(c - p, axis=1) > radius
    return largest_part(V, F, keep)


@pytest.mark.parametrize("name", ["kitten_genus1.off", "maxplanck_closed.obj", "genus2"])
def test_holes_cut_anywhere_are_filled_closed_and_manifold(name):
    from stages.pipeline import repair_arrays
    if name == "genus2":
        V, F = genus2_plate()
    else:
        from stages.io import read_mesh
        V, F, _, _ = read_mesh(shared(name))
    at = build_atlas(V, F, target_chart_faces=1500)
    # holes centred on seam edges of the atlas (where a cut would fall) and inside charts
    E = np.sort(np.r_[F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], axis=1)
    fl = np.repeat(at.labels, 3)
    order = np.lexsort((E[:, 1], E[:, 0]))
    same = np.all(E[order][1:] == E[order][:-1], axis=1)
    i = order[:-1][same]
    j = order[1:][same]
    seam = E[i][fl[i] != fl[j]]
    rng = np.random.default_rng(0)
    diag = float(np.linalg.norm(np.ptp(V, axis=0)))
    pick = seam[rng.choice(len(seam), size=2, replace=False)]
    centres = list(V[pick].mean(axis=1)) + [V[F[rng.integers(len(F))]].mean(axis=0)]
    Vh, Fh = _cut_holes(V, F, centres, 0.04 * diag)
    nloops = len(boundary_loops(Fh, len(Vh)))
    assert nloops >= 2
    cfg = compose(["input=x.ply", "holes.fill_all=true"])
    st, rep = repair_arrays(Vh, Fh, cfg)
    assert all(h["filled"] for h in rep["holes"]), [h.get("reason") for h in rep["holes"]]
    t = topology_summary(st.F, len(st.V))
    assert t.boundary_loops == 0 and t.edge_manifold
    assert is_edge_manifold(st.F)
