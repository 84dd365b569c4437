"""Tests of dde/optimize.py: Newton, L-BFGS and SQP on the §2.3 MES energy (Lévy 2003).

The case: a disc of radius 1 triangulated with Triangle in parameter space, a hole
of radius 0.35 cut out of it, lifted by a smooth height field; the hole is filled by
:func:`dde.fill.fill_holes_in_chart` (200 new vertices).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import triangle
import yaml

from dde.energy import MESEnergy
from dde.fill import FillOptions, fill_holes_in_chart
from dde.optimize import METHODS, Convergence, _free_dofs, _psd_project, minimize_mes
from dde.topology import boundary_loops

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "optimize"
# tight enough that each method's own stopping error is far below the tolerances below
TIGHT = {
    "newton": Convergence(rel_decrease=1e-14, rel_gradient=1e-10, max_iterations=50),
    "bfgs": Convergence(rel_decrease=1e-14, rel_gradient=1e-10, max_iterations=5000),
    # SQP converges linearly: 2000 iterations (a few seconds) do not reach 1e-10
    "sqp": Convergence(rel_decrease=1e-14, rel_gradient=1e-10, max_iterations=2000),
}


def _height(x, y):
    return 0.3 * np.sin(1.5 * x) * np.cos(y) + 0.2 * x ** 2


def _disc_with_hole():
    N = 96
    t = np.linspace(0.0, 2.0 * np.pi, N, endpoint=False)
    P = np.c_[np.cos(t), np.sin(t)]
    S = np.c_[np.arange(N), (np.arange(N) + 1) % N]
    T = triangle.triangulate({"vertices": P, "segments": S}, "pqa0.002Q")
    UV, F = T["vertices"], T["triangles"].astype(np.int64)
    F = F[np.linalg.norm(UV[F].mean(axis=1), axis=1) > 0.35]  # cut the hole
    used = np.unique(F)
    remap = np.full(UV.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    UV, F = UV[used], remap[F]
    V = np.c_[UV, _height(UV[:, 0], UV[:, 1])]
    return V, F


@pytest.fixture(scope="module", params=["xyz", "normal"])
def case(request):
    """The same hole filled with each method, for the paper's free 3D vertices (xyz)
    and for displacements along the normals (the pipeline's default), from the harmonic
    guess: a start far from the minimum (the energy falls fourfold), which asks more of
    the optimizers than the pipeline's biharmonic one."""
    V, F = _disc_with_hole()
    loops = boundary_loops(F, V.shape[0])
    assert len(loops) == 2  # the disc's outline, then the hole
    fills = {}
    for m in METHODS:
        _, res = fill_holes_in_chart(V, F, [loops[1].vertices],
                                     options=FillOptions(method=m, convergence=TIGHT[m], skinny_max_rounds=0,
                                                         dof=request.param, initial_guess="harmonic"))
        fills[m] = res[0]
    diag = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    return V, F, fills, diag


def _local_system(V, fill):
    """The system that fill_holes_in_chart optimized: X0 (its initial guess), UV, F, free."""
    nl = fill.local_vertices.size
    X0 = np.vstack([V[fill.local_vertices], fill.initial_points])
    free = np.zeros(X0.shape[0], dtype=bool)
    free[nl:] = True
    return X0, fill.local_uv, fill.local_faces, free


def _free_setup(case):
    """The Newton fill's local system: its harmonic guess, faces, consistent energy on the
    free vertices, their indices and their unit normals."""
    from dde.geometry import vertex_normals
    V, _, fills, _ = case
    X0, UV, F, free = _local_system(V, fills["newton"])
    en = MESEnergy.build(UV, F, weighting="consistent", free=free)
    fidx = np.nonzero(free)[0]
    return X0, F, en, fidx, vertex_normals(X0, F)[fidx]


def test_case_is_the_intended_one(case):
    V, F, fills, _ = case
    assert fills["newton"].points.shape == (200, 3)
    for m in METHODS:
        assert fills[m].optimizer.method == m
        assert np.array_equal(fills[m].initial_points, fills["newton"].initial_points)


def test_newton_and_bfgs_reach_the_same_minimum(case):
    _, _, fills, diag = case
    n, b = fills["newton"], fills["bfgs"]
    assert n.optimizer.converged and b.optimizer.converged
    En, Eb = n.optimizer.energy_final, b.optimizer.energy_final
    assert abs(En - Eb) <= 1e-6 * abs(En)          # measured 1.4e-12
    assert np.abs(n.points - b.points).max() <= 1e-6 * diag  # measured 9e-9
    assert En < n.optimizer.energy_initial / 4       # 24.48 -> 5.5065


def test_sqp_approaches_the_same_minimum(case):
    # SQP is linear: after 2000 iterations its energy is 1.9e-8 (relative) above
    # Newton's and its positions are 1.4e-6 of the bounding-box diagonal away, so the
    # position tolerance here is 2e-6, not the 1e-6 asserted between Newton and BFGS.
    _, _, fills, diag = case
    n, s = fills["newton"], fills["sqp"]
    En, Es = n.optimizer.energy_final, s.optimizer.energy_final
    assert Es >= En - 1e-12 * abs(En)  # Newton's is the minimum
    assert abs(En - Es) <= 1e-6 * abs(En)
    assert np.abs(n.points - s.points).max() <= 2e-6 * diag


def test_newton_converges_quadratically_from_the_harmonic_guess(case):
    V, _, fills, _ = case
    X0, UV, F, free = _local_system(V, fills["newton"])
    conv = Convergence(rel_decrease=0.0, rel_gradient=1e-8, max_iterations=50)
    r = minimize_mes(X0, UV, F, free, method="newton", convergence=conv)
    assert r.converged and r.stop_reason == "rel_gradient"
    assert r.iterations <= 8  # measured 6, every step a full exact Newton step
    assert r.step_kinds[-3:] == ["exact"] * 3
    # quadratic: each of the last steps squares the relative gradient, roughly
    grads = []
    for k in range(1, r.iterations + 1):
        rk = minimize_mes(X0, UV, F, free, method="newton",
                          convergence=Convergence(0.0, 0.0, k))
        grads.append(rk.gradient_final / rk.gradient_initial)
    assert grads[-1] <= 1e-8
    assert grads[-1] <= 10.0 * grads[-2] ** 2 and grads[-2] <= 10.0 * grads[-3] ** 2


def test_free_hessian_matches_finite_differences(case):
    """The (3k, 3k) matrix Newton solves with is the derivative of the free gradient."""
    V, _, fills, _ = case
    X0, UV, F, free = _local_system(V, fills["newton"])
    energy = MESEnergy.build(UV, F, free=free)
    fidx = np.nonzero(free)[0]
    dof = _free_dofs(fidx)
    H = energy.hessian(X0)[dof][:, dof].toarray()
    assert np.allclose(H, H.T, rtol=0, atol=1e-10 * np.abs(H).max())
    rng = np.random.default_rng(1)
    h = 1e-6
    for col in rng.choice(dof.size, size=12, replace=False):
        v, c = fidx[col // 3], col % 3
        Xp, Xm = X0.copy(), X0.copy()
        Xp[v, c] += h
        Xm[v, c] -= h
        fd = (energy.gradient(Xp)[fidx] - energy.gradient(Xm)[fidx]).reshape(-1) / (2 * h)
        assert np.abs(fd - H[:, col]).max() <= 1e-6 * np.abs(H[:, col]).max()


def test_assembled_free_systems_are_the_restricted_matrices(case):
    """The free-variable systems Newton and SQP factorize, summed from per-edge blocks on
    their precomputed sparsity pattern (``_FreeVariables``), are the full sparse
    matrices of dde.energy restricted to the free variables: the Hessian (3k x 3k), the
    Hessian along the normals ``Dᵀ H D`` (k x k) and ``2Q_ff ∘ d dᵀ``; a shift lands on
    the diagonal."""
    import scipy.sparse as sp
    from dde.optimize import _FreeVariables, _SQPMatrix
    X0, F, en, fidx, d = _free_setup(case)
    k = fidx.size
    X = X0.copy()
    X[fidx] += 0.05 * np.random.default_rng(3).standard_normal((k, 1)) * d  # off the harmonic guess
    fv = _FreeVariables(en, fidx, d)
    dof = _free_dofs(fidx)
    Hff = en.hessian(X)[dof][:, dof]
    A = fv.pattern(reduced=False)(en.edge_hessian_blocks(X)).toarray()
    assert np.abs(A - Hff.toarray()).max() <= 1e-12 * np.abs(A).max()
    Dm = sp.csr_matrix((d.reshape(-1), (np.arange(3 * k), np.repeat(np.arange(k), 3))), shape=(3 * k, k))
    Hn = (Dm.T @ Hff @ Dm).toarray()
    blocks = en.reduced_hessian_blocks(X, fv.D, en.reduced_setup(fv.D, fv.gram))
    An = fv.pattern(reduced=True)(blocks).toarray()
    assert np.abs(An - Hn).max() <= 1e-12 * np.abs(Hn).max()
    Q = 2.0 * en.sqp_matrix(X)[fidx][:, fidx].toarray() * (d @ d.T)
    Aq = _SQPMatrix(en, fidx, d, fv)(X).toarray()
    assert np.abs(Aq - Q).max() <= 1e-12 * np.abs(Q).max()
    pat = fv.pattern(reduced=True)
    data = pat.data(blocks)
    assert np.array_equal(pat.matrix(data, shift=2.0).toarray() - pat.matrix(data).toarray(), 2.0 * np.eye(k))


def test_free_pattern_lookup_table_equals_sorting_and_scipy_assembly(case, monkeypatch):
    """The sparsity pattern of the free-variable systems is the same whether its entries
    are deduplicated through the n² lookup table (small systems) or by sorting (large
    ones), and a matrix of the pattern (a shallow copy of its template) is the matrix
    scipy's COO -> CSR conversion assembles from the same blocks, canonical, with its own
    data."""
    import scipy.sparse as sp
    import dde.optimize as opt
    X0, F, en, fidx, d = _free_setup(case)
    k = fidx.size
    fv = opt._FreeVariables(en, fidx, d)
    for reduced, blocks in ((True, en.reduced_hessian_blocks(X0, fv.D, en.reduced_setup(fv.D, fv.gram))),
                            (False, en.edge_hessian_blocks(X0))):
        table = opt._FreeHessian(en.stencils, fv.fmap, k, reduced)
        monkeypatch.setattr(opt, "_DENSE_PATTERN_MAX", 0)
        sort = opt._FreeHessian(en.stencils, fv.fmap, k, reduced)
        monkeypatch.undo()
        for name in ("indices", "indptr", "slot", "diag"):
            assert np.array_equal(getattr(table, name), getattr(sort, name)), name
        # scipy: every block entry between two free variables, summed by COO -> CSR
        n = table.n
        ids = fv.fmap[en.stencils]
        if not reduced:
            ids = np.where(ids[:, :, None] >= 0, 3 * ids[:, :, None] + np.arange(3), -1).reshape(-1, 12)
        m = ids.shape[1]
        rows, cols = np.repeat(ids, m, axis=1).reshape(-1), np.tile(ids, (1, m)).reshape(-1)
        ok = (rows >= 0) & (cols >= 0)
        ref = sp.coo_matrix((blocks.reshape(-1)[ok], (rows[ok], cols[ok])), shape=(n, n)).tocsr()
        ref.sum_duplicates()
        A = table(blocks)
        B = table(2.0 * blocks, shift=1.0)
        assert isinstance(A, sp.csr_matrix) and A.has_canonical_format and A.shape == (n, n)
        assert np.array_equal(A.indptr, ref.indptr) and np.array_equal(A.indices, ref.indices)
        assert np.abs(A.data - ref.data).max() <= 1e-14 * np.abs(ref.data).max()
        assert A.data is not B.data  # each matrix owns its entries
        assert np.array_equal(B.toarray(), (2.0 * A + sp.identity(n)).toarray())
        x = np.random.default_rng(5).standard_normal(n)
        assert np.allclose(A @ x, ref @ x, rtol=0, atol=1e-13 * np.abs(ref.data).max() * np.abs(x).sum())


def test_psd_projection_of_edge_blocks(case):
    V, _, fills, _ = case
    X0, UV, F, free = _local_system(V, fills["newton"])
    B = MESEnergy.build(UV, F, free=free).edge_hessian_blocks(X0)
    P = _psd_project(B)
    assert np.linalg.eigvalsh(B).min() < 0  # the exact blocks are indefinite here
    scale = np.abs(B).max()
    assert np.linalg.eigvalsh(P).min() >= -1e-10 * scale
    assert np.allclose(P, np.swapaxes(P, 1, 2), rtol=0, atol=1e-12 * scale)
    S = np.einsum("eij,ekj->eik", B, B)  # PSD blocks are left unchanged
    assert np.allclose(_psd_project(S), S, rtol=0, atol=1e-9 * np.abs(S).max())


def test_energy_traces_are_non_increasing(case):
    _, _, fills, _ = case
    for m in METHODS:
        o = fills[m].optimizer
        trace = np.asarray(o.energy_trace)
        assert trace.size == o.iterations + 1
        assert trace[0] == o.energy_initial and trace[-1] == o.energy_final
        assert np.all(np.diff(trace) <= 0.0), m
        assert len(o.step_kinds) == o.iterations


@pytest.mark.parametrize("method", METHODS)
def test_fixed_vertices_are_bit_identical(case, method):
    V, _, fills, _ = case
    X0, UV, F, free = _local_system(V, fills["newton"])
    X0 = X0 + 1e-3 * np.random.default_rng(2).standard_normal(X0.shape)  # not round numbers
    r = minimize_mes(X0, UV, F, np.nonzero(free)[0], method=method,
                     convergence=Convergence(max_iterations=5))
    assert np.array_equal(r.X[~free], X0[~free])
    assert r.energy_final < r.energy_initial
    assert 1 <= r.iterations <= 5 and r.seconds >= 0.0


@pytest.mark.parametrize("method", METHODS)
def test_stationary_start_stops_at_once(method):
    UV = np.array([[0.0, 0], [1, 0], [0, 1], [1, 1], [0.4, 0.45]])
    F = np.array([[0, 1, 4], [1, 3, 4], [3, 2, 4], [2, 0, 4]])
    X0 = np.c_[UV @ np.array([[1.0, 0.2], [0.3, 1.0]]), UV[:, 0] * 0.5]  # affine image
    r = minimize_mes(X0, UV, F, [4], method=method)
    assert r.converged and r.iterations == 0
    assert np.array_equal(r.X, X0)


@pytest.mark.parametrize("method", METHODS)
def test_a_zero_area_parameter_triangle_at_a_free_vertex_is_an_optimization_error(method):
    """The §2.3 coefficients divide by the parameter-space area (Eq. 5): with a triangle of
    zero area next to the free vertex they are not finite.  Newton's PSD projection then
    raised numpy's LinAlgError ("eigenvalues did not converge") out of the dde stage, on a
    noisy ball-pivoting mesh of pymeshlab's chameleon.pts with fill.initial_guess=harmonic;
    it is now an OptimizationError, which the fill's fallbacks catch."""
    from dde.errors import OptimizationError

    UV = np.array([[0.0, 0], [1, 0], [0, 1], [1, 1], [0.5, 0.0]])  # the centre on the edge 0-1
    F = np.array([[0, 1, 4], [1, 3, 4], [3, 2, 4], [2, 0, 4]])
    X0 = np.c_[UV, np.array([0, 0, 0, 0, 0.3])]
    with pytest.raises(OptimizationError, match="degenerate parameter-space triangle"):
        minimize_mes(X0, UV, F, [4], method=method)


def test_unknown_method_is_refused():
    with pytest.raises(ValueError, match="method must be one of"):
        minimize_mes(np.zeros((3, 3)), np.zeros((3, 2)), np.array([[0, 1, 2]]), [0],
                     method="gauss-newton")


@pytest.mark.parametrize("method", METHODS)
def test_config_presets_share_the_keys(method):
    ref = yaml.safe_load((CONFIGS / "sqp.yaml").read_text())
    cfg = yaml.safe_load((CONFIGS / f"{method}.yaml").read_text())
    assert set(cfg) == set(ref)
    assert cfg["method"] == method
    conv = Convergence(rel_decrease=float(cfg["rel_decrease"]),
                       rel_gradient=float(cfg["rel_gradient"]),
                       max_iterations=int(cfg["max_iterations"]))
    assert 0 < conv.rel_decrease < 1 and 0 < conv.rel_gradient < 1 and conv.max_iterations > 0
    for line in (CONFIGS / f"{method}.yaml").read_text().splitlines()[1:]:
        assert "#" in line, f"uncommented key in {method}.yaml: {line}"


def test_three_methods_reach_the_same_minimum_on_a_real_chart(demo_scan):
    """The largest hole of the demo scan (a real Stanford scan) in its per-hole chart."""
    from conftest import compose
    from stages import charts, cleanup, holes, load

    cfg = compose([f"input={demo_scan}", "charts=per_hole"])
    st = charts.run(holes.run(cleanup.run(load.run(None, None, path=str(demo_scan)), cfg.cleanup),
                              cfg.holes), cfg.charts)
    chart = next(c for c in st.charts if 0 in c.holes)
    loop = chart.hole_loops[chart.holes.index(0)]
    V = st.V[chart.vertices]
    diag = st.diag
    fills = {}
    for m in METHODS:
        _, (r,) = fill_holes_in_chart(V, chart.F, [loop], vertex_ids=chart.vertices,
                                      options=FillOptions(method=m, convergence=TIGHT[m], skinny_max_rounds=0))
        fills[m] = r
    E = {m: f.optimizer.energy_final for m, f in fills.items()}
    for m in ("bfgs", "sqp"):
        assert E[m] == pytest.approx(E["newton"], rel=1e-6)
        assert np.max(np.linalg.norm(fills[m].points - fills["newton"].points, axis=1)) < 1e-6 * diag
    assert fills["newton"].optimizer.iterations <= 6


def test_decrease_is_the_energy_difference_without_cancellation(case, request):
    """MESEnergy.decrease(X, S) = F(X+S) - F(X): equal to the difference of two values
    for a large step, and still exact for a step whose decrease is far below the
    round-off of F (where it must match the second-order Taylor expansion)."""
    V, _, fills, _ = case
    X0, UV, F, free = _local_system(V, fills["newton"])
    en = MESEnergy.build(UV, F, free=free, weighting=FillOptions().weighting)  # the fixture's
    rng = np.random.default_rng(3)
    S = np.zeros_like(X0)
    S[free] = 1e-2 * rng.standard_normal((int(free.sum()), 3))
    E0 = en.value(X0)
    assert en.decrease(X0, S) == pytest.approx(en.value(X0 + S) - E0, rel=1e-9)
    # at the minimum the decrease of a small step is second order, far below the
    # round-off of F: the difference of two values is noise there, decrease() is not
    nl = fills["newton"].local_vertices.size
    Xs = X0.copy()
    Xs[nl:] = fills["newton"].points
    from dde.geometry import vertex_normals
    d = vertex_normals(X0, F)[free]  # the optimizer's directions (dof="normal")
    t = 1e-6 * rng.standard_normal(int(free.sum()))
    S = np.zeros_like(X0)
    S[free] = t[:, None] * d if request.node.callspec.params["case"] == "normal" else 1e-6 * rng.standard_normal(d.shape)
    g = en.gradient(Xs)
    dof = _free_dofs(np.nonzero(free)[0])
    s = S[free].reshape(-1)
    H = en.hessian(Xs)[dof][:, dof]
    q = 0.5 * float(s @ (H @ s))
    lam = np.sqrt(1e-14 * E0 / abs(q))  # a step whose decrease is 1e-14 F
    S, s = lam * S, lam * s
    taylor = float(np.sum(g * S)) + 0.5 * float(s @ (H @ s))
    assert 0.5e-14 * E0 < abs(taylor) < 2e-14 * E0  # second order: g ≈ 0 at the minimum
    assert en.decrease(Xs, S) == pytest.approx(taylor, rel=1e-4)
    naive = en.value(Xs + S) - en.value(Xs)
    assert abs(naive - taylor) > 1e-3 * abs(taylor)  # why decrease() exists


@pytest.mark.parametrize("method", ["newton", "sqp"])
def test_reused_factorization_takes_the_same_steps(case, method):
    """Conjugate gradients preconditioned by the last factorization reach the same
    minimum as a factorization per iteration, with fewer factorizations."""
    V, _, fills, diag = case
    X0, UV, F, free = _local_system(V, fills["newton"])
    conv = Convergence(rel_decrease=0.0, rel_gradient=1e-9, max_iterations=200)
    kw = dict(method=method, convergence=conv, dof="normal", backend="superlu")
    a = minimize_mes(X0, UV, F, free, reuse_factorization=True, **kw)
    b = minimize_mes(X0, UV, F, free, reuse_factorization=False, **kw)
    assert a.converged and b.converged
    assert b.factorizations >= b.iterations and b.cg_iterations == 0
    assert a.factorizations < b.factorizations and a.cg_iterations > 0
    assert a.energy_final == pytest.approx(b.energy_final, rel=1e-10)
    assert np.abs(a.X - b.X).max() <= 1e-8 * diag
    assert a.iterations <= b.iterations + 1


def test_small_banded_systems_are_factorized_every_time(case, monkeypatch):
    """With a Cholesky backend the systems of a minimization are factorized banded
    (PatternCholesky); below REUSE_MIN_FACTOR_FLOPS a factorization is cheaper than the
    CG iterations it would save, so every system is factorized even with
    reuse_factorization on.  Above it (threshold 0 here) CG takes over again.  All three
    reach SuperLU's minimum."""
    import dde.optimize as opt

    V, _, fills, diag = case
    X0, UV, F, free = _local_system(V, fills["newton"])
    conv = Convergence(rel_decrease=0.0, rel_gradient=1e-9, max_iterations=200)
    kw = dict(method="newton", convergence=conv, dof="normal")
    ref = minimize_mes(X0, UV, F, free, backend="superlu", **kw)
    fidx = np.flatnonzero(free)
    en = MESEnergy.build(UV, F, free=free)
    pc = opt._FreeVariables(en, fidx, np.ones((fidx.size, 3))).pattern(True).cholesky("cholespy")
    assert pc.banded and pc.factor_flops() < opt.REUSE_MIN_FACTOR_FLOPS  # the case is small
    small = minimize_mes(X0, UV, F, free, backend="cholespy", **kw)
    assert small.converged and small.cg_iterations == 0 and small.factorizations >= small.iterations
    monkeypatch.setattr(opt, "REUSE_MIN_FACTOR_FLOPS", 0.0)
    reused = minimize_mes(X0, UV, F, free, backend="cholespy", **kw)
    assert reused.converged and reused.cg_iterations > 0 and reused.factorizations < small.factorizations
    for r in (small, reused):
        assert r.energy_final == pytest.approx(ref.energy_final, rel=1e-10)
        assert np.abs(r.X - ref.X).max() <= 1e-8 * diag


def test_banded_route_with_free_3d_positions_reaches_superlus_minimum(case):
    """dof="xyz": Newton's systems are 3k x 3k (3x3 blocks), its SQP warm start's k x k
    for x, y and z at once; both through PatternCholesky with cholespy, Newton reaches
    the minimum it reaches with SuperLU's LU."""
    V, _, fills, diag = case
    X0, UV, F, free = _local_system(V, fills["newton"])
    conv = Convergence(rel_decrease=0.0, rel_gradient=1e-9, max_iterations=200)
    kw = dict(method="newton", convergence=conv, dof="xyz", warm_start_sqp_iterations=2)
    ref = minimize_mes(X0, UV, F, free, backend="superlu", **kw)
    got = minimize_mes(X0, UV, F, free, backend="cholespy", **kw)
    assert ref.converged and got.converged
    assert got.energy_final == pytest.approx(ref.energy_final, rel=1e-9)
    assert np.abs(got.X - ref.X).max() <= 1e-6 * diag


def test_preconditioned_lbfgs_needs_far_fewer_iterations_than_scipys(case):
    V, _, fills, diag = case
    X0, UV, F, free = _local_system(V, fills["newton"])
    conv = Convergence(rel_decrease=0.0, rel_gradient=1e-8, max_iterations=5000)
    pre = minimize_mes(X0, UV, F, free, method="bfgs", convergence=conv, dof="normal")
    raw = minimize_mes(X0, UV, F, free, method="bfgs", convergence=conv, dof="normal",
                       bfgs_preconditioner="none")
    newton = minimize_mes(X0, UV, F, free, method="newton", convergence=conv, dof="normal")
    assert pre.converged and pre.stop_reason == "rel_gradient"
    assert pre.iterations * 5 <= raw.iterations  # measured 16 vs 300+
    assert pre.energy_final == pytest.approx(newton.energy_final, rel=1e-9)
    assert np.abs(pre.X - newton.X).max() <= 1e-6 * diag


def _cold_and_warm_newton(case, dof: str, max_iterations: int):
    """Newton on the case's local system from the harmonic guess, and after 2 SQP
    iterations (relative gradient 1e-9, SuperLU): ``(cold, warm, diagonal)``."""
    V, _, fills, diag = case
    X0, UV, F, free = _local_system(V, fills["newton"])
    conv = Convergence(rel_decrease=0.0, rel_gradient=1e-9, max_iterations=max_iterations)
    kw = dict(method="newton", convergence=conv, dof=dof, backend="superlu")
    return minimize_mes(X0, UV, F, free, **kw), minimize_mes(X0, UV, F, free, warm_start_sqp_iterations=2, **kw), diag


def test_sqp_warm_start_shares_its_factorization_with_newton(case):
    """Newton after 2 SQP iterations (the pipeline's default) reaches the same minimum as
    Newton from the harmonic guess; the SQP steps are counted, the stopping test is
    relative to the harmonic guess's gradient, and Newton's systems are solved by CG
    preconditioned with the SQP factorization (no second factorization here)."""
    cold, warm, diag = _cold_and_warm_newton(case, dof="normal", max_iterations=50)
    assert cold.converged and warm.converged and warm.stop_reason == "rel_gradient"
    assert warm.step_kinds[:2] == ["sqp", "sqp"] and set(warm.step_kinds[2:]) == {"exact"}
    assert warm.iterations == len(warm.step_kinds) == len(warm.energy_trace) - 1
    assert warm.gradient_initial == pytest.approx(cold.gradient_initial, rel=1e-12)
    assert warm.gradient_final <= 1e-9 * warm.gradient_initial
    assert warm.factorizations == 1 and warm.cg_iterations > 0
    assert warm.energy_final == pytest.approx(cold.energy_final, rel=1e-10)
    assert np.abs(warm.X - cold.X).max() <= 1e-7 * diag
    assert np.all(np.diff(warm.energy_trace) <= 0)


def test_sqp_warm_start_before_newton_with_free_3d_positions(case):
    """With ``dof="xyz"`` Newton's system is 3k x 3k while the warm start's 2Q_ff is k x k
    (one matrix for x, y and z): the factorization preconditions CG on the three
    coordinates at once, and Newton reaches the minimum it reaches from the harmonic guess
    (this combination used to raise on the size mismatch)."""
    cold, warm, diag = _cold_and_warm_newton(case, dof="xyz", max_iterations=80)
    assert cold.converged and warm.converged
    assert warm.step_kinds[:2] == ["sqp", "sqp"] and warm.cg_iterations > 0
    assert warm.energy_final == pytest.approx(cold.energy_final, rel=1e-9)
    assert np.abs(warm.X - cold.X).max() <= 1e-6 * diag


@pytest.mark.parametrize("attached", [False, True])
def test_sqp_matrix_by_one_product_is_the_assembled_one(case, attached):
    """_SQPMatrix.once (R̃ᵀR̃, the L-BFGS preconditioner) has the entries of the
    pattern-based assembly that SQP iterates with, along the normals and in xyz."""
    from dde.energy import AttachedEnergy
    from dde.geometry import vertex_normals
    from dde.optimize import _SQPMatrix

    V, _, fills, _ = case
    X0, UV, F, free = _local_system(V, fills["newton"])
    en = MESEnergy.build(UV, F, free=free)
    if attached:
        rng = np.random.default_rng(3)
        en = AttachedEnergy.attach(en, rng.uniform(0.1, 1.0, len(X0)), X0)
    fidx = np.nonzero(free)[0]
    d = vertex_normals(X0, F)[fidx]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    for dd in (None, d):
        sm = _SQPMatrix(en, fidx, dd)
        A, B = sm(X0).toarray(), sm.once(X0).toarray()
        assert A.shape == (fidx.size, fidx.size)
        assert np.abs(A - B).max() <= 1e-12 * np.abs(A).max()


def test_newton_leaves_the_exact_hessian_when_its_model_fails_far_from_the_minimum():
    """A full exact-Hessian step that lowers F by much less than its quadratic model
    predicts (½ gᵀp) says the iterate is still far from the minimum: the next step is
    the projected (PSD) one.  On the hole cut into pymeshlab's coloured airplane (a sharp
    wing) Newton kept the exact steps and took 9 iterations; with the test it takes 8,
    and the minimum is the same."""
    import sys

    from conftest import ROOT
    sys.path.insert(0, str(ROOT / "scripts"))
    import bench_optimizers as bo
    from dde.parameterize import lscm

    case = bo.scan_case("pymeshlab:colored_airplane.ply")
    s = bo.local_system(case, lscm(case.V, case.F), weighting="consistent")
    conv = Convergence(rel_decrease=0.0, rel_gradient=1e-8, max_iterations=50)
    r = minimize_mes(s.X0, s.UV, s.F, s.free, method="newton", weighting="consistent", convergence=conv,
                     dof="normal", backend="cholespy")
    q = minimize_mes(s.X0, s.UV, s.F, s.free, method="sqp", weighting="consistent", convergence=conv,
                     dof="normal", backend="cholespy")
    assert r.converged and r.step_kinds[:2] == ["exact", "projected"] and r.iterations <= 8
    assert abs(r.energy_final - q.energy_final) <= 1e-6 * q.energy_final
    assert np.abs(r.X - q.X).max() <= 1e-6 * case.diag
