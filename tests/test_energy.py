"""MES energy of §2.3: oracles (affine planes, a hand-derived cylinder) and derivatives."""
import numpy as np
import pytest

from conftest import grid
from dde.energy import AttachedEnergy, MESEnergy, mes_energy, mes_gradient, mes_hessian


def test_zero_on_affine_image_of_parameterization():
    rng = np.random.default_rng(0)
    UV, F = grid(7, 6, 0.7, 1.3)
    UV = UV + 0.05 * rng.normal(size=UV.shape)  # any triangulation of the parameter plane
    A = rng.normal(size=(2, 3))
    V = UV @ A + rng.normal(size=3)
    assert mes_energy(V, UV, F) == pytest.approx(0.0, abs=1e-20)


def test_positive_on_plane_with_non_affine_parameterization():
    rng = np.random.default_rng(1)
    UV, F = grid(6, 6)
    V = np.c_[UV, np.zeros(len(UV))]
    UVj = UV + 0.2 * rng.normal(size=UV.shape)
    e = mes_energy(V, UVj, F)
    assert e > 0.1  # the energy couples curvature and conformality
    assert mes_energy(V, UV, F) == pytest.approx(0.0, abs=1e-20)


@pytest.mark.parametrize("k,m,radius", [(6, 4, 2.0), (12, 8, 2.0), (10, 3, 0.5)])
def test_cylinder_matches_hand_derived_value(k, m, radius):
    """An open cylinder sector of k flat strips of angle α and m rows, parameterized
    isometrically (u along the chord, v along the axis).  Inside a strip the map is
    affine, so only the k-1 interior axial edges per row contribute, each with
    ||t1 - t2||² = 4 sin²(α/2) and A(T)+A(T') = hu·hv:
        F = (1/6) (k-1) m 4 sin²(α/2) / (hu hv)."""
    alpha = np.pi / k  # a half cylinder
    hu = 2 * radius * np.sin(alpha / 2)  # chord length: isometric, hence conformal
    hv = 0.7
    UV, F = grid(k + 1, m + 1, hu, hv)
    i = np.round(UV[:, 0] / hu).astype(int)
    V = np.c_[radius * np.cos(i * alpha), radius * np.sin(i * alpha), UV[:, 1]]
    expected = (k - 1) * m * 4 * np.sin(alpha / 2) ** 2 / (hu * hv) / 6
    assert mes_energy(V, UV, F) == pytest.approx(expected, rel=1e-12)


def _field(seed=3):
    rng = np.random.default_rng(seed)
    UV, F = grid(6, 5, 0.9, 1.1)
    V = np.c_[UV, 0.3 * np.sin(UV[:, 0]) * np.cos(UV[:, 1])] + 0.05 * rng.normal(size=(len(UV), 3))
    return V, UV, F


@pytest.mark.parametrize("weighting", ["paper", "consistent"])
def test_gradient_matches_finite_differences(weighting):
    V, UV, F = _field()
    g = mes_gradient(V, UV, F, weighting=weighting)
    h = 1e-6
    fd = np.zeros_like(V)
    for a in range(V.shape[0]):  # test only: central differences per coordinate
        for c in range(3):
            Vp, Vm = V.copy(), V.copy()
            Vp[a, c] += h
            Vm[a, c] -= h
            fd[a, c] = (mes_energy(Vp, UV, F, weighting=weighting) - mes_energy(Vm, UV, F, weighting=weighting)) / (2 * h)
    assert np.max(np.abs(g - fd)) < 1e-7 * max(1.0, np.max(np.abs(g)))


def test_hessian_matches_finite_differences_of_gradient():
    V, UV, F = _field(4)
    H = mes_hessian(V, UV, F).toarray()
    assert np.max(np.abs(H - H.T)) < 1e-12 * np.max(np.abs(H))
    h = 1e-6
    fd = np.zeros_like(H)
    for a in range(V.shape[0]):
        for c in range(3):
            Vp, Vm = V.copy(), V.copy()
            Vp[a, c] += h
            Vm[a, c] -= h
            fd[:, 3 * a + c] = ((mes_gradient(Vp, UV, F) - mes_gradient(Vm, UV, F)) / (2 * h)).ravel()
    assert np.max(np.abs(H - fd)) < 1e-6 * np.max(np.abs(H))


def test_restriction_to_free_vertices_changes_only_a_constant():
    V, UV, F = _field(5)
    free = np.zeros(len(V), bool)
    free[[7, 8, 13]] = True
    full = MESEnergy.build(UV, F)
    part = MESEnergy.build(UV, F, free=free)
    V2 = V.copy()
    V2[free] += 0.1
    assert full.value(V2) - full.value(V) == pytest.approx(part.value(V2) - part.value(V), rel=1e-12)
    assert np.allclose(full.gradient(V)[free], part.gradient(V)[free], rtol=1e-12, atol=1e-14)


def test_energy_scales_like_inverse_h_squared_under_refinement():
    """NOTES.md: the paper's weight makes F grow like 1/h² on a cylinder; the
    consistent weight converges."""
    vals, cons = [], []
    for k in (8, 16, 32):
        alpha = np.pi / k
        hu = 2 * 2.0 * np.sin(alpha / 2)
        UV, F = grid(k + 1, k + 1, hu, hu)
        i = np.round(UV[:, 0] / hu).astype(int)
        V = np.c_[2 * np.cos(i * alpha), 2 * np.sin(i * alpha), UV[:, 1]]
        vals.append(mes_energy(V, UV, F))
        cons.append(mes_energy(V, UV, F, weighting="consistent"))
    assert vals[1] / vals[0] == pytest.approx(4.0, rel=0.1) and vals[2] / vals[1] == pytest.approx(4.0, rel=0.1)
    assert cons[2] / cons[1] == pytest.approx(1.0, rel=0.1)


def test_reduced_hessian_blocks_are_the_projected_blocks():
    V, UV, F = _field(6)
    e = MESEnergy.build(UV, F)
    rng = np.random.default_rng(0)
    D = rng.normal(size=(e.stencils.shape[0], 4, 3))
    B = e.edge_hessian_blocks(V).reshape(-1, 4, 3, 4, 3)
    expected = np.einsum("epi,epiqj,eqj->epq", D, B, D)
    assert np.allclose(e.reduced_hessian_blocks(V, D), expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


@pytest.mark.parametrize("attached", [False, True])
def test_fused_trial_is_the_decrease_and_the_gradient_at_the_trial_point(attached):
    """MESEnergy.trial(X, fidx, step): F(X') - F(X) and ∇F at X' = X + step on the free
    rows, against differences of values (a step large enough for them to be accurate)
    and central finite differences of F at X'; the value and the gradient that follow at
    X' come from the trial's cached pass and must be the same as a fresh energy's."""
    V, UV, F = _field(7)
    rng = np.random.default_rng(2)
    free = np.zeros(len(V), bool)
    free[[7, 8, 9, 13, 14, 19]] = True
    fidx = np.nonzero(free)[0]
    w, Xref = rng.uniform(0.5, 2.0, len(V)), V + 0.01 * rng.normal(size=V.shape)

    def make():
        e = MESEnergy.build(UV, F, free=free)
        return AttachedEnergy.attach(e, w, Xref) if attached else e
    en = make()
    step = 0.05 * rng.normal(size=(fidx.size, 3))
    E0 = en.value(V)
    dE, Xn, Gf = en.trial(V, fidx, step)
    expected = V.copy()
    expected[fidx] += step
    assert np.array_equal(Xn, expected)
    fresh = make()
    assert dE == pytest.approx(fresh.value(Xn) - E0, rel=1e-10)
    h = 1e-6
    fd = np.zeros_like(Gf)
    for r, a in enumerate(fidx):  # test only: central differences per coordinate
        for c in range(3):
            Vp, Vm = Xn.copy(), Xn.copy()
            Vp[a, c] += h
            Vm[a, c] -= h
            fd[r, c] = (fresh.value(Vp) - fresh.value(Vm)) / (2 * h)
    assert np.max(np.abs(Gf - fd)) < 1e-7 * max(1.0, np.max(np.abs(Gf)))
    # the cached pass at X' is the energy there
    assert en.value(Xn) == pytest.approx(make().value(Xn), rel=1e-13)
    assert np.allclose(en.gradient(Xn), make().gradient(Xn), rtol=1e-12, atol=1e-13 * np.abs(Gf).max())
