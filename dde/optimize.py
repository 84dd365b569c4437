"""Minimization of the discrete MES energy over the free vertices (paper, step 5, §2.3).

§2.3 names three strategies (after Nocedal and Wright) and Table 1 compares them;
all three are here, on one interface (:func:`minimize_mes`):

``method="sqp"`` is the paper's SQP iteration: at iteration k the norms ``|J_T w2|``
and ``|J_T' w2|`` are frozen, which turns F into a quadratic form ``Σ_c X_cᵀ Q X_c``
with one sparse SPD matrix ``Q`` shared by x, y and z (see
:meth:`dde.energy.MESEnergy.sqp_matrix`).  As the paper says, ``2Q`` is used as an
approximation of ∇²F: the step solves ``2 Q_ff d = -∇F_f`` with the exact gradient
(one k x k matrix, three right-hand sides), followed by an Armijo backtracking line
search.  With the exact gradient the fixed point is a true stationary point of F, the
same minimum that Newton and BFGS reach; minimizing the frozen quadratic itself would
stop at a point where ∇F ≠ 0 (it ignores the projection in ∂(a/|a|)/∂a).  Every
accepted step lowers F.  It converges linearly.

The norms are frozen at the current positions, starting from the initial guess (the
paper initializes them to 1 at the first iteration, which discards the initial
guess; ``sqp_first_norms="one"`` restores that behaviour).

``method="newton"`` is Newton's method with the exact analytic Hessian
(:meth:`dde.energy.MESEnergy.edge_hessian_blocks`, or along the normals
:meth:`~dde.energy.MESEnergy.reduced_hessian_blocks`; the paper's came from Maple)
restricted to the free variables, so x, y and z are coupled in one system.  An
iteration tries the exact Newton step first; it is kept when the solve succeeds, the
step is a descent direction (equivalently ``dᵀ H d > 0``) and the Armijo line search
accepts it.  Otherwise the Hessian is made positive semi-definite edge by edge (the
negative eigenvalues of every edge block are clamped to 0) and Levenberg-Marquardt
damping ``μ·mean|diag H|·I`` is added, μ growing tenfold until a step is accepted and
shrinking tenfold after each success.  An exact step that needed backtracking means
the quadratic model is poor here, so the next iteration starts from the projected
one; after a full exact step or a projected step, the exact one is tried again.
Near the minimum the exact Hessian is positive definite, full steps are accepted
and the convergence is quadratic (from the initial guess of a hole fill, a handful
of iterations, all exact).  A relative diagonal shift ``1e-12·mean|diag H|`` guards
the factorization against singularity; it does not move the stationary point, since
the gradient is exact.

Factorize once, solve many (``reuse_factorization``): the Hessians of successive
Newton iterations, like the SQP matrices, differ little, so after the first
factorization each system is solved by conjugate gradients preconditioned with the
last factorization (:class:`_ReusedFactorization`); a fresh factorization is made
only when they do not converge in 20 iterations or meet negative curvature.  The
matrix is still the exact Hessian; the Newton system is solved to the forcing term
``min(1e-2, |g|/|g_0|)``, which keeps the convergence quadratic (inexact Newton,
Nocedal and Wright §7.1).  On the initial guess of a hole fill, one or two
factorizations serve all iterations.  Every factorization of a minimization goes
through one :class:`dde.linalg.PatternCholesky` per sparsity pattern (with a Cholesky
backend: a band on a reverse Cuthill-McKee ordering computed once, 5-7 times cheaper
than a sparse factorization on these systems), and below
:data:`REUSE_MIN_FACTOR_FLOPS` a factorization costs less than the CG iterations it
would save, so small systems are factorized every time.

``method="bfgs"`` is L-BFGS (memory 10; Nocedal and Wright, Alg. 7.4) preconditioned
by the SQP matrix ``2Q_ff`` at the initial guess, factorized once, on the same line
search as the others (:func:`_lbfgs`).  Unpreconditioned L-BFGS needs thousands of
iterations on this energy, whose conditioning grows like ``1/h²``;
``bfgs_preconditioner="none"`` runs scipy's L-BFGS-B that way, for comparison.  The
preconditioner is assembled by one sparse product and, for the holes of a few thousand
vertices, factorized as a band after reverse Cuthill-McKee in single precision
(:func:`dde.linalg.factorize_spd`): measured on the 1,683 free vertices of face000,
2.5 ms where cholespy took 8.3 ms; a larger band goes to the sparse backend.

The line search compares energies through the decrease of :meth:`dde.energy.MESEnergy.trial`
(as :meth:`~dde.energy.MESEnergy.decrease` forms it), ``F(x+s) - F(x)`` formed without
cancellation, in one pass over the edges that also gives the gradient at the trial
point (the next iterate when the step is accepted, as it is at most iterations): near the minimum the decrease of a
step is below the round-off of F (about 1e-16 F), and comparing two values of F
stalls every method there (measured: L-BFGS and SQP stopped at a relative gradient
of 1e-6 to 1e-7 before it).

All methods share one convergence test (:class:`Convergence`): stop when the relative
energy decrease of an accepted step falls below ``rel_decrease``, or the gradient norm
over the free vertices falls below ``rel_gradient`` times its initial value, or after
``max_iterations`` iterations, or (a stage's time budget) once ``time.perf_counter()``
passes ``deadline`` (``stop_reason="time_budget"``, the last accepted iterate).  When no
step lowers F any more (round-off near the minimum), the method stops with
``stop_reason="no_descent"``, converged when the gradient is below ``1e-6`` times its
initial value.

Resource guard: before every sparse factorization, its memory is estimated from the
matrix's size and number of entries (:func:`dde.linalg.factor_memory_estimate`; for the
band route, the band and its factor, exactly); above
``max_memory_gb`` a :class:`~dde.errors.ResourceError` is raised instead of factorizing
(it is not an :class:`~dde.errors.OptimizationError`, so no fallback step retries it).
The largest estimate of a minimization is ``memory_estimate_mb`` in its result.

What this does not handle: F is not convex, and from a crude initial guess with
folded triangles none of the methods is guaranteed to reach the minimum of the
initial guess; Newton then takes many damped iterations (the pipeline starts from
the initial guess, where it takes a handful).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields

import numpy as np
import scipy.optimize as so
import scipy.sparse as sp

from .energy import AttachedEnergy, MESEnergy, as_mask
from .errors import OptimizationError
from .geometry import vertex_normals
from .linalg import PatternCholesky, factorize, factorize_spd
from .topology import checked_mesh

METHODS = ("sqp", "newton", "bfgs")
DOFS = ("xyz", "normal")



@dataclass(frozen=True)
class Convergence:
    """The stopping rule shared by every optimizer."""

    rel_decrease: float = 1e-7
    rel_gradient: float = 1e-8
    max_iterations: int = 100
    deadline: float | None = None  # a time.perf_counter() value: stop there (a stage's time budget)


@dataclass(frozen=True)
class OptimizerSettings:
    """The :func:`minimize_mes` settings that every operator's options carry (hole
    filling, border extrapolation, smoothing, blending: :class:`~dde.fill.FillOptions`,
    ``ExtendOptions``, ``SmoothOptions``, ``BlendOptions`` derive from it and may change
    a default); :func:`minimize_kwargs` passes them on."""

    method: str = "newton"               # "newton", "bfgs" or "sqp"
    weighting: str = "consistent"        # "consistent" or "paper", see dde.energy
    sqp_first_norms: str = "current"     # SQP: "current" or "one" (the paper's first iteration)
    warm_start_sqp_iterations: int = 0   # Newton/BFGS: SQP iterations first (a count)
    dof: str = "normal"                  # "normal" or "xyz" (the paper)
    reuse_factorization: bool = True     # Newton/SQP: CG preconditioned by the last factorization
    bfgs_preconditioner: str = "sqp"     # BFGS: "sqp" or "none" (scipy L-BFGS-B)
    convergence: Convergence = field(default_factory=Convergence)
    backend: str = "cholespy"            # sparse factorization, see dde.linalg
    max_memory_gb: float | None = None   # resource guard of every sparse factorization (GB; None: no limit)


@dataclass
class OptimizeResult:
    X: np.ndarray
    method: str
    iterations: int
    energy_initial: float
    energy_final: float
    energy_trace: list = field(default_factory=list)
    gradient_initial: float = 0.0
    gradient_final: float = 0.0
    converged: bool = False
    stop_reason: str = ""
    seconds: float = 0.0
    # per accepted step, the model that produced it: "sqp", "exact" or "projected"
    # (Newton), "lbfgs"
    step_kinds: list = field(default_factory=list)
    # sparse factorizations, and conjugate-gradient iterations (Newton's reused
    # factorization, see ``reuse_factorization``)
    factorizations: int = 0
    cg_iterations: int = 0
    memory_estimate_mb: float = 0.0  # the largest factorization's estimate (dde.linalg.factor_memory_estimate)

    def summary(self) -> dict:
        return {
            "method": self.method,
            "iterations": self.iterations,
            "energy_initial": self.energy_initial,
            "energy_final": self.energy_final,
            "gradient_initial": self.gradient_initial,
            "gradient_final": self.gradient_final,
            "converged": self.converged,
            "stop_reason": self.stop_reason,
            "energy_trace": list(self.energy_trace),
            "seconds": self.seconds,
            "factorizations": self.factorizations,
            "cg_iterations": self.cg_iterations,
            "memory_estimate_mb": self.memory_estimate_mb,
        }


def _energy_floor(energy: MESEnergy) -> float:
    # F is a sum of ω_e ||â-b̂||² with ||â-b̂||² <= 4, so Σω is its natural scale
    return 1e-15 * float(np.sum(energy.weight))


def _free_gradient(gf: np.ndarray, d: np.ndarray | None) -> np.ndarray:
    """The gradient over the free variables, flat, from its rows ``gf`` (``(k, 3)``) on
    the free vertices: their coordinates (``(3k,)``), or their displacements along the
    directions ``d`` (``dof="normal"``, ``(k,)``)."""
    return gf.reshape(-1) if d is None else np.einsum("kc,kc->k", gf, d)


def _start(energy: MESEnergy, X: np.ndarray, fidx: np.ndarray, d: np.ndarray | None = None,
           known: tuple | None = None):
    """F, ∇F on the free vertices (``(k, 3)``) and |∇F_f| at the initial guess, and the
    early exit when it is a minimum already (``None`` otherwise).  ``known``: ``(F,
    ∇F_f)`` at ``X`` when the caller has them (the end of an SQP warm start), instead of
    evaluating them again."""
    E0, G = (energy.value(X), energy.gradient(X)[fidx]) if known is None else known
    g = _free_gradient(G, d)
    g0 = float(np.sqrt(g @ g))
    done = None
    if g0 == 0.0 or fidx.size == 0:
        done = (X, 0, E0, [E0], [], g0, g0, True, "stationary")
    elif E0 <= _energy_floor(energy):
        done = (X, 0, E0, [E0], [], g0, g0, True, "energy_zero")
    return E0, G, g, g0, done


def _descent(energy: MESEnergy, X: np.ndarray, fidx: np.ndarray, conv: Convergence,
             candidates, max_backtracks: int = 12, d: np.ndarray | None = None,
             g_ref: float | None = None, start: tuple | None = None, end: dict | None = None,
             feedback: dict | None = None):
    """The loop shared by SQP and Newton: steps, Armijo backtracking, stopping test.

    The relative-gradient test compares with ``g_ref`` when given (after an SQP warm
    start: the gradient at the initial guess, so that the warm start and Newton stop
    on one criterion), else with the gradient at ``X``.  ``start``: ``(F, ∇F_f)`` at
    ``X`` if known (``∇F_f``: the ``(k, 3)`` rows of the free vertices); ``end``: a dict
    that receives ``F`` and ``∇F_f`` at the returned point (``"E"``, ``"G"``), so that a
    warm start hands them on.

    Every line-search evaluation is one fused pass over the edges
    (:meth:`dde.energy.MESEnergy.trial`): the exact decrease and the gradient at the
    trial point, which is the next iterate when the step is accepted.

    ``candidates(X, g, it)``, ``g`` the gradient over the free variables
    (:func:`_free_gradient`), yields ``(kind, step)`` pairs, ``step`` a ``(k, 3)`` array
    over ``fidx``, to try in turn until the line search accepts one; it is told
    whether a candidate was accepted through ``send``: the accepted step length, or
    ``False``.  Steps that are not descent directions are skipped.
    """
    E0, G, g, g0, done = _start(energy, X, fidx, d, start)
    if end is not None:
        end["E"], end["G"] = E0, G
    if done is not None:
        return done
    trace, kinds = [E0], []
    floor = _energy_floor(energy)
    E, gnorm, it = E0, g0, 0
    g_stop = conv.rel_gradient * (g0 if g_ref is None else g_ref)
    reason, converged = "max_iterations", False
    while it < conv.max_iterations:
        if conv.deadline is not None and time.perf_counter() > conv.deadline:
            reason = "time_budget"
            break
        accepted = False
        gen = candidates(X, g, it)
        try:
            kind, step = next(gen)
            while True:
                slope = float(G.ravel() @ step.ravel())
                if slope < 0:
                    t = 1.0
                    for _ in range(max_backtracks):  # Armijo backtracking
                        # F(X+S) - F(X) without cancellation, and ∇F_f at X+S
                        dE, Xn, Gn = energy.trial(X, fidx, step if t == 1.0 else t * step)
                        if math.isfinite(dE) and dE <= 1e-4 * t * slope:
                            # F along the iterations as F(x0) plus the accurate decreases:
                            # non-increasing, within round-off of energy.value(Xn)
                            En = E + dE
                            accepted = True
                            break
                        t *= 0.5
                if accepted:
                    if feedback is not None:
                        feedback["dE"], feedback["slope"] = dE, slope
                    try:
                        gen.send(t)
                    except StopIteration:
                        pass
                    break
                kind, step = gen.send(False)
        except StopIteration:
            pass
        it += 1
        if not accepted:
            reason = "no_descent"
            converged = gnorm <= 1e-6 * g0
            break
        rel = -dE / max(abs(E), 1e-300)
        X, E, G = Xn, En, Gn
        trace.append(E)
        kinds.append(kind)
        g = _free_gradient(G, d)
        gnorm = float(np.sqrt(g @ g))
        if end is not None:
            end["E"], end["G"] = E, G
        if E <= floor:
            reason, converged = "energy_zero", True
            break
        if gnorm <= g_stop:
            reason, converged = "rel_gradient", True
            break
        if rel < conv.rel_decrease:
            reason, converged = "rel_decrease", True
            break
    return X, it, E0, trace, kinds, g0, gnorm, converged, reason


def _sqp(energy: MESEnergy, X: np.ndarray, free: np.ndarray, conv: Convergence,
         first_norms: str, backend: str, max_backtracks: int = 12, d: np.ndarray | None = None,
         stats: dict | None = None, reuse_factorization: bool = True, tol: float = 1e-4,
         lin: "_ReusedFactorization | None" = None, g_ref: float | None = None,
         fv: _FreeVariables | None = None, start: tuple | None = None, end: dict | None = None):
    """SQP (see the module docstring).  Every iteration solves ``2Q_ff s = -∇F_f`` with
    ``Q`` frozen at the current positions; with ``reuse_factorization`` the solve is by
    conjugate gradients (to ``tol``, relative) preconditioned by the last factorized
    ``2Q_ff``, which changes little from one iteration to the next.  ``lin`` and ``fv``
    share the factorizations and the free-variable setup with a following Newton run
    (the SQP warm start), ``start`` and ``end`` F and ∇F (see :func:`_descent`)."""
    fidx = np.nonzero(free)[0]
    fv = _FreeVariables(energy, fidx, d) if fv is None else fv
    st = {"factorizations": 0, "cg_iterations": 0} if stats is None else stats
    st.setdefault("factorizations", 0)
    st.setdefault("cg_iterations", 0)
    if lin is None:
        lin = _ReusedFactorization(backend, st, enabled=reuse_factorization)
    sqp_matrix = _SQPMatrix(energy, fidx, d, fv)

    def expand(x):  # free variables -> (k, 3) displacements
        return x.reshape(-1, 3) if d is None else x[:, None] * d

    def candidates(X, g, it):
        # the k x k matrix 2Q_ff (one for x, y and z: three right-hand sides), or along d
        # the model x^T (I3 ⊗ 2Q) x with x = d t, that is t^T (2Q ∘ d dᵀ) t
        M = sqp_matrix(None if (it == 0 and first_norms == "one") else X)
        x = lin.solve(M, -g if d is not None else -g.reshape(-1, 3), tol, sqp_matrix.pattern)
        if x is None:
            raise OptimizationError("the SQP matrix 2Q_ff could not be factorized")
        if float(x.reshape(-1) @ g) >= 0:  # cannot happen with an SPD model; round-off guard
            x = -g
        yield "sqp", expand(x)

    return _descent(energy, X, fidx, conv, candidates, max_backtracks, d, g_ref, start, end)


def _free_dofs(fidx: np.ndarray) -> np.ndarray:
    """Indices ``3*v + c`` of the free vertices' coordinates, in the order of ``X[fidx]``."""
    return (3 * fidx[:, None] + np.arange(3)[None]).reshape(-1)


def _psd_project(blocks: np.ndarray) -> np.ndarray:
    """Clamp the negative eigenvalues of every symmetric ``(12, 12)`` block to 0."""
    try:
        w, U = np.linalg.eigh(blocks)
    except np.linalg.LinAlgError:  # a non-finite block: a degenerate triangle went through
        raise OptimizationError("the per-edge Hessian blocks cannot be projected (eigenvalues did not "
                                "converge: non-finite entries)") from None
    return np.einsum("eij,ej,ekj->eik", U, np.maximum(w, 0.0), U)


# a sparsity pattern of an n x n system is deduplicated with a lookup table over all n²
# positions up to this many (8 bytes each: 8 MB), by sorting the entries' keys above it
_DENSE_PATTERN_MAX = 1 << 20


def _unique_keys(key: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(key, return_inverse=True)`` for keys in ``[0, n²)``: through a table
    over the ``n²`` positions when it is small (no sort; measured 2x faster on the systems of
    a hole fill), else by ``np.unique``."""
    if n * n > _DENSE_PATTERN_MAX:
        return np.unique(key, return_inverse=True)
    used = np.zeros(n * n, dtype=bool)  # np.flatnonzero is fastest on booleans
    used[key] = True
    ukey = np.flatnonzero(used)
    table = np.empty(n * n, dtype=np.intp)  # read only where used
    table[ukey] = np.arange(ukey.size)
    return ukey, table[key]


class _FreeHessian:
    """Assembles the Hessian of F restricted to the free variables from per-edge blocks.

    The sparsity pattern is the same at every iteration, so it is computed once: the
    entries of the blocks that couple two free variables are summed into a CSR matrix
    with one ``bincount`` (no ``(3n, 3n)`` matrix, no COO conversion per iteration), and
    the matrices of the pattern are made from one template without scipy's constructor
    (:meth:`matrix`).  Blocks are the ``(E, 12, 12)`` ones of
    :meth:`MESEnergy.edge_hessian_blocks`, or with ``dof="normal"`` the ``(E, 4, 4)`` ones
    of :meth:`MESEnergy.reduced_hessian_blocks`.
    """

    def __init__(self, stencils: np.ndarray, fmap: np.ndarray, k: int, reduced: bool):
        fi = fmap[stencils]  # (E, 4): free index of each stencil vertex, -1 if fixed
        E = stencils.shape[0]
        if reduced:
            ids, self.n = fi, k
        else:
            ids = np.where(fi[:, :, None] >= 0, 3 * fi[:, :, None] + np.arange(3), -1).reshape(E, 12)
            self.n = 3 * k
        m = ids.shape[1]
        rows = np.repeat(ids, m, axis=1).reshape(-1)
        cols = np.tile(ids, (1, m)).reshape(-1)
        kept = (rows >= 0) & (cols >= 0)
        key = rows[kept] * self.n + cols[kept]
        ukey, inv = _unique_keys(key, self.n)  # sorted row-major: CSR order
        self.indices = (ukey % self.n).astype(np.int32)
        # row r's entries are the keys in [r n, (r + 1) n)
        self.indptr = np.searchsorted(ukey, np.arange(self.n + 1) * self.n).astype(np.int32)
        self.nnz = ukey.size
        # the CSR position of every block entry; entries that touch a fixed variable go
        # to one extra slot, dropped, so the blocks are summed without a gather
        self.slot = np.full(rows.size, self.nnz, dtype=np.int64)
        self.slot[kept] = inv
        # positions of the diagonal entries in the CSR data (every free variable has one)
        self.diag = np.searchsorted(ukey, np.arange(self.n) * (self.n + 1))
        # canonical CSR (sorted, no duplicates): scipy's constructor checks it once here
        self._template = sp.csr_matrix((np.zeros(self.nnz), self.indices, self.indptr), shape=(self.n, self.n))

    def data(self, blocks: np.ndarray, psd: bool = False) -> np.ndarray:
        """The CSR data (``(nnz,)``, in this pattern) of the sum of the blocks, each made
        positive semi-definite first with ``psd``."""
        B = _psd_project(blocks) if psd else blocks
        return np.bincount(self.slot, weights=B.reshape(-1), minlength=self.nnz + 1)[:self.nnz]

    def matrix(self, data: np.ndarray, shift=None) -> sp.csr_matrix:
        """The matrix of this pattern with entries ``data``, plus ``diag(shift)`` (a
        scalar or one value per variable) when given, without a sparse addition.

        A new ``csr_matrix`` that shares the pattern's index arrays (never modified) and
        owns ``data`` (copied when shifted): a shallow copy of the template, since
        scipy's constructor, which checks the index arrays again, costs 20-40 times as
        much on these small systems and is called at every iteration."""
        if shift is not None:
            data = data.copy()
            data[self.diag] += shift
        H = object.__new__(type(self._template))
        H.__dict__.update(self._template.__dict__)
        H.data = data
        return H

    def __call__(self, blocks: np.ndarray, psd: bool = False, shift=None) -> sp.csr_matrix:
        return self.matrix(self.data(blocks, psd), shift)

    def cholesky(self, backend: str) -> PatternCholesky:
        """The :class:`~dde.linalg.PatternCholesky` of this pattern (its ordering and band
        layout computed on first use and kept): the factorizations of its matrices."""
        f = self.__dict__.get("_cholesky")
        if f is None or f.backend != backend:
            f = PatternCholesky(self.indptr, self.indices, self.n, backend=backend)
            self.__dict__["_cholesky"] = f
        return f


class _FreeVariables:
    """The free variables of one minimization and what depends only on them and on the
    energy's stencils, not on the positions: their indices, along the directions ``d``
    the direction of every stencil vertex (zero for a fixed one) and its Gram matrix
    ``D_p·D_q``, and the sparsity patterns of the free-variable systems
    (:class:`_FreeHessian`), each built on first use (L-BFGS needs none of them).  Made
    once per :func:`minimize_mes` call; an SQP warm start and the Newton run that
    follows share it."""

    def __init__(self, energy: MESEnergy, fidx: np.ndarray, d: np.ndarray | None):
        self.energy, self.fidx, self.d, self.k = energy, fidx, d, fidx.size
        self.fmap = np.full(energy.n_vertices, -1, dtype=np.int64)
        self.fmap[fidx] = np.arange(self.k)
        self._patterns: dict = {}
        self._D = self._gram = None

    @property
    def D(self) -> np.ndarray | None:
        """The direction of every stencil vertex, ``(E, 4, 3)`` (``None`` in xyz)."""
        if self._D is None and self.d is not None:
            # fmap is -1 on a fixed vertex: a zero row appended to d is its direction
            self._D = np.vstack([self.d, np.zeros((1, 3))])[self.fmap[self.energy.stencils]]
        return self._D

    @property
    def gram(self) -> np.ndarray | None:
        """``D_p·D_q`` on every stencil, ``(E, 4, 4)`` (``None`` in xyz)."""
        if self._gram is None and self.d is not None:
            D = self.D
            self._gram = np.matmul(D, np.swapaxes(D, 1, 2))
        return self._gram

    def pattern(self, reduced: bool) -> _FreeHessian:
        """The :class:`_FreeHessian` of the k x k (``reduced``) or 3k x 3k systems."""
        if reduced not in self._patterns:
            self._patterns[reduced] = _FreeHessian(self.energy.stencils, self.fmap, self.k, reduced)
        return self._patterns[reduced]


def _pcg(H: sp.csr_matrix, shift: float, b: np.ndarray, precond, tol: float, maxit: int):
    """Preconditioned conjugate gradients on ``(H + shift·I) x = b`` from ``x = 0``.

    Returns ``(x, iterations)`` once ``|b - (H + shift I) x| <= tol |b|``, or ``None`` when
    a direction of non-positive curvature is met (``H`` is not positive definite on
    the Krylov space), the preconditioner is not positive (``rᵀ M r <= 0``), or ``maxit``
    iterations do not reach ``tol``.  With positive curvature all along, every iterate
    is a descent direction for the quadratic model (``bᵀ x > 0``).
    """
    x = np.zeros_like(b)
    r = b.copy()
    bn2 = float(b @ b)
    if bn2 == 0.0:
        return x, 0
    stop2 = tol * tol * bn2  # squared norms: |r| <= tol |b|
    z = precond(r)
    rz = float(r @ z)
    if not rz > 0.0:
        return None
    p = z.copy()
    for it in range(1, maxit + 1):  # Krylov iterations, not a loop over mesh elements
        Hp = H @ p
        if shift:
            Hp += shift * p
        pHp = float(p @ Hp)
        if not pHp > 0.0:
            return None
        alpha = rz / pHp
        x += alpha * p
        r -= alpha * Hp
        if float(r @ r) <= stop2:
            return x, it
        z = precond(r)
        rz_new = float(r @ z)
        if not rz_new > 0.0:
            return None
        p *= rz_new / rz
        p += z
        rz = rz_new
    return None


# below this many flops (dde.linalg.PatternCholesky.factor_flops) a factorization costs
# less than the CG iterations it saves, whose cost on small systems is mostly per-call
# overhead: every system is then factorized.  Newton from the harmonic guess along the
# normals, median of 30, factorizing every system against reusing (time ratio):
# 2.2e4 flops (54 unknowns) 0.95, 1.8e5 (129) 0.86, 4.9e5 (230) 1.01, 6.4e5 (345) 1.01,
# 1.3e6 (341) 1.05, 2.1e6 (516) 1.07
REUSE_MIN_FACTOR_FLOPS = 5e5


class _ReusedFactorization:
    """Solves a sequence of SPD-like systems ``A_k x = b`` whose matrices change slowly
    (Newton's exact Hessians, SQP's ``2Q``): by conjugate gradients preconditioned
    with the factorization of an earlier ``A_j`` when they converge within ``max_cg``
    iterations, else by factorizing ``A_k``, which becomes the new preconditioner.
    ``stats["max_memory_gb"]`` is the memory guard of every factorization (a
    :class:`~dde.errors.ResourceError` propagates), ``stats["memory_estimate_mb"]``
    the largest estimate."""

    def __init__(self, backend: str, stats: dict, enabled: bool = True, max_cg: int = 20):
        self.backend, self.stats, self.enabled, self.max_cg = backend, stats, enabled, max_cg
        self.ref, self.ref_n = None, 0

    def factorize(self, A, keep: bool = True, pattern: "_FreeHessian | None" = None):
        """A fresh factorization (counted), or ``None`` when it fails.  ``pattern``: the
        :class:`_FreeHessian` that made ``A``, whose :meth:`~_FreeHessian.cholesky`
        factorizes it (banded, on an ordering computed once per pattern)."""
        mem = self.stats.get("max_memory_gb")
        try:
            if pattern is None:
                solve = factorize(A, backend=self.backend, max_memory_gb=mem, stats=self.stats)
            else:
                solve = pattern.cholesky(self.backend).factorize(A, max_memory_gb=mem, stats=self.stats)
        except OptimizationError:  # singular or not SPD: the caller falls back
            return None
        self.stats["factorizations"] += 1
        if keep:
            self.ref, self.ref_n = solve, A.shape[0]
        return solve

    def _preconditioner(self, n: int):
        """The kept factorization as a preconditioner of an ``n x n`` system: itself, or for
        Newton with free 3D positions (``dof="xyz"``, 3k unknowns, vertex-major) after an
        SQP warm start, whose ``2Q_ff`` is k x k and acts on x, y and z alike, applied to
        the three coordinates at once; None when the sizes do not match."""
        if self.ref is None:
            return None
        if n == self.ref_n:
            return self.ref
        if n == 3 * self.ref_n:
            return lambda r, f=self.ref: f(r.reshape(-1, 3)).reshape(-1)
        return None

    def solve(self, A, b: np.ndarray, tol: float, pattern: "_FreeHessian | None" = None):
        """``x`` with ``|b - A x| <= tol |b|`` (or exactly, by a factorization), or
        ``None`` when ``A`` cannot be factorized (``pattern``: see :meth:`factorize`)."""
        reuse = self.enabled and (pattern is None
                                  or pattern.cholesky(self.backend).factor_flops() > REUSE_MIN_FACTOR_FLOPS)
        pre = self._preconditioner(A.shape[0]) if reuse else None
        if pre is not None:
            cols = [b] if b.ndim == 1 else list(b.T)  # several right-hand sides: one by one
            outs = []
            for c in cols:
                out = _pcg(A, 0.0, c, pre, tol, self.max_cg)
                if out is None:
                    break
                self.stats["cg_iterations"] += out[1]
                outs.append(out[0])
            else:
                return outs[0] if b.ndim == 1 else np.stack(outs, axis=1)
        solve = self.factorize(A, pattern=pattern)
        return None if solve is None else solve(b)


# Newton keeps taking exact-Hessian steps while each one, taken in full, lowers F by at least
# this fraction of the decrease its quadratic model predicts; on 64 hole systems of real scans
# (bench_optimizers' columns, cut discs of the shared meshes, pymeshlab's and pymeshfix's
# scans) the two that needed 8 and 9 iterations need 7 and 8, every other the same
EXACT_MODEL_AGREEMENT = 0.25


def _newton(energy: MESEnergy, X: np.ndarray, free: np.ndarray, conv: Convergence,
            backend: str, max_backtracks: int = 12, regularization: float = 1e-12,
            max_damping_tries: int = 8, d: np.ndarray | None = None,
            stats: dict | None = None, reuse_factorization: bool = True, max_cg: int = 20,
            lin: "_ReusedFactorization | None" = None, g_ref: float | None = None,
            fv: _FreeVariables | None = None, start: tuple | None = None):
    fidx = np.nonzero(free)[0]
    fv = _FreeVariables(energy, fidx, d) if fv is None else fv
    if d is not None:  # the direction of every stencil vertex, zero for a fixed one
        Dst = fv.D
        setup = energy.reduced_setup(Dst)  # its own Gram matrices, in its layout
    assemble = fv.pattern(reduced=d is not None)
    extra = energy.attachment_diagonal(fidx, d)
    # mu: LM damping of the projected model, relative to mean|diag H|;
    # exact_ok: the last exact step was accepted without backtracking (or a projected
    # step was accepted), so the exact Hessian is tried first at the next iteration;
    # lin keeps the last exact factorization, the preconditioner of the next solves
    state = {"mu": 1e-4, "exact_ok": True}
    st = {"factorizations": 0, "cg_iterations": 0} if stats is None else stats
    st.setdefault("factorizations", 0)
    st.setdefault("cg_iterations", 0)
    if lin is None:
        lin = _ReusedFactorization(backend, st, enabled=reuse_factorization, max_cg=max_cg)
    gref = {"g0": g_ref}
    fb: dict = {}

    def expand(step):  # a step in the free variables as (k, 3) displacements
        return step.reshape(-1, 3) if d is None else step[:, None] * d

    def direct(hd, shift, g):
        solve = lin.factorize(assemble.matrix(hd, shift), keep=False, pattern=assemble)
        return None if solve is None else -solve(g)

    def exact_step(hd, shift, g):
        """The Newton step on the exact Hessian, to the forcing tolerance
        ``η = min(1e-2, |g|/|g_0|)`` (inexact Newton; ``η = O(|g|)`` keeps the
        convergence quadratic), by :class:`_ReusedFactorization`."""
        gn = math.sqrt(float(g @ g))
        if gref["g0"] is None:
            gref["g0"] = gn
        eta = max(min(1e-2, gn / gref["g0"]), 1e-14)
        x = lin.solve(assemble.matrix(hd, shift), -g, eta, assemble)
        return x

    def candidates(X, g, it):
        if d is None:
            blocks = energy.edge_hessian_blocks(X)
        else:
            blocks = energy.reduced_hessian_blocks(X, Dst, setup)
        hd = assemble.data(blocks)  # the Hessian's CSR data
        if extra is not None:  # the attachment term's Hessian (smoothing)
            hd[assemble.diag] += extra
        scale = float(np.abs(hd[assemble.diag]).mean()) or 1.0
        # 1. the exact Newton step; it is a descent direction iff dᵀHd > 0
        if state["exact_ok"]:
            step = exact_step(hd, regularization * scale, g)
            if step is not None and float(g @ step) < 0:
                t = yield "exact", expand(step)
                if t:
                    # the exact Hessian again next time only if its model predicted this
                    # step: taken in full, and its decrease at least EXACT_MODEL_AGREEMENT
                    # of the model's, ½ gᵀp for the Newton step p (a trust region's test);
                    # otherwise the surface is still far from the minimum, where the
                    # projected model (step 2) goes further
                    rho = fb["dE"] / (0.5 * fb["slope"]) if t == 1.0 else 0.0
                    state["exact_ok"] = rho >= EXACT_MODEL_AGREEMENT
                    return
        # 2. per-edge PSD projection with Levenberg-Marquardt damping
        hp = assemble.data(blocks, psd=True)
        if extra is not None:
            hp[assemble.diag] += extra
        mu = state["mu"]
        for _ in range(max_damping_tries):
            step = direct(hp, (mu + regularization) * scale, g)
            if step is not None:
                t = yield "projected", expand(step)
                if t:
                    state["mu"] = max(mu / 10.0, 1e-8)
                    state["exact_ok"] = True
                    return
            mu *= 10.0
        state["mu"] = mu

    return _descent(energy, X, fidx, conv, candidates, max_backtracks, d, g_ref, start, feedback=fb)


class _SQPMatrix:
    """``2 Q_ff`` of the SQP model (k x k, shared by x, y and z), or along the directions
    ``d`` the ``(k, k)`` matrix ``2Q_ff ∘ d dᵀ``, assembled from per-edge ``(4, 4)``
    blocks ``2 ω r_p r_q (d_p·d_q)`` (``r = α/|a| - β/|b|``, a row of the ``R`` of
    :meth:`MESEnergy.sqp_matrix`) on a sparsity pattern computed once (for the
    iterations of SQP), or by one sparse product (:meth:`once`, for a matrix assembled
    once: the L-BFGS preconditioner)."""

    def __init__(self, energy: MESEnergy, fidx: np.ndarray, d: np.ndarray | None,
                 fv: _FreeVariables | None = None):
        fv = _FreeVariables(energy, fidx, d) if fv is None else fv
        self.energy, self.fv = energy, fv
        # per vertex: with xyz the k x k matrix is shared by the three coordinates
        ex = energy.attachment_diagonal(fidx, d)
        self.extra = None if ex is None else (ex[::3] if d is None else ex)
        self._W = None

    @property
    def W(self) -> np.ndarray:
        """The positions-independent factor of the blocks: ``2ω (d_p·d_q)``."""
        if self._W is None:
            w2 = (2.0 * self.energy.weight)[:, None, None]
            self._W = w2 if self.fv.gram is None else w2 * self.fv.gram
        return self._W

    def __call__(self, X: np.ndarray | None) -> sp.csr_matrix:
        en = self.energy
        if X is None:  # the paper's first iteration: norms 1
            r = en.alpha - en.beta
        else:
            _, _, na, nb = en._ab(X)
            r = en.alpha / na[:, None] - en.beta / nb[:, None]
        B = r[:, :, None] * r[:, None, :] * self.W
        # the attachment term (extra) is quadratic: its model is exact
        return self.pattern(B, shift=self.extra)

    @property
    def pattern(self) -> _FreeHessian:
        """The k x k pattern of the matrices of :meth:`__call__`."""
        return self.fv.pattern(reduced=True)

    def once(self, X: np.ndarray) -> sp.csr_matrix:
        """The matrix at ``X`` as ``R̃ᵀ R̃``, without the pattern of :meth:`__call__` (whose
        set-up costs more than an assembly): row ``e`` of ``R̃`` is ``√(2ω) r`` on the
        free stencil vertices; along the directions, every entry ``(p, q)`` of the product
        is then multiplied by ``d_p·d_q``.  Same entries as :meth:`__call__` (up to
        round-off); column indices not sorted."""
        en, fv = self.energy, self.fv
        _, _, na, nb = en._ab(X)
        r = (en.alpha / na[:, None] - en.beta / nb[:, None]) * np.sqrt(2.0 * en.weight)[:, None]
        fi = fv.fmap[en.stencils]
        kept = fi >= 0
        indptr = np.concatenate([[0], np.cumsum(np.count_nonzero(kept, axis=1))])
        at = np.flatnonzero(kept)  # row-major, as CSR wants; indices gather faster than a mask
        R = sp.csr_matrix((r.reshape(-1)[at], fi.reshape(-1)[at], indptr), shape=(fi.shape[0], fv.k))
        A = (R.T @ R).tocsr()  # 2Q_ff
        if fv.d is not None:  # 2Q_ff ∘ d dᵀ: every entry (p, q) times d_p·d_q
            dT = np.ascontiguousarray(fv.d.T)
            rows = np.repeat(np.arange(fv.k), np.diff(A.indptr))
            A.data *= sum(dT[c][rows] * dT[c][A.indices] for c in range(3))
        if self.extra is not None:
            A = (A + sp.diags(self.extra)).tocsr()
        return A


def _lbfgs(energy: MESEnergy, X: np.ndarray, free: np.ndarray, conv: Convergence,
           backend: str, memory: int = 10, max_backtracks: int = 12,
           d: np.ndarray | None = None, stats: dict | None = None, fv: _FreeVariables | None = None,
           start: tuple | None = None):
    """Preconditioned L-BFGS (Nocedal and Wright, Alg. 7.4) on the shared descent loop.

    The initial inverse Hessian of the two-loop recursion is ``γ M⁻¹`` with ``M = 2Q_ff``,
    the SQP matrix of §2.3 at the initial guess (SPD; factorized once), and
    ``γ = sᵀMs / sᵀy`` from the last pair: the scale ``1/c`` of a Hessian ``≈ c M``
    along ``s`` (the Barzilai-Borwein step in the ``M`` norm).  ``sᵀy / yᵀM⁻¹y``
    estimates the same scale but costs a second solve per iteration; measured on the
    five columns of ``scripts/bench_optimizers.py``, ``sᵀMs / sᵀy`` took as many or
    one fewer iterations (face000 14 instead of 15).  Without it, L-BFGS on this energy (whose
    conditioning grows like ``1/h²``) needs thousands of iterations; with it, tens.
    Pairs with ``sᵀy <= 0`` (F is not convex) are skipped; when the direction is not
    accepted, the history is cleared and ``-M⁻¹g`` is tried.
    """
    fidx = np.nonzero(free)[0]
    st = {} if stats is None else stats
    # factorized once: banded after reverse Cuthill-McKee when its band is narrow (the
    # hole fills of a few thousand vertices: faster than a general sparse Cholesky)
    Mk = _SQPMatrix(energy, fidx, d, fv).once(X)
    # (a band in float32: half the memory traffic of every solve, and a preconditioner
    # needs no more; measured: the same iterations on the five bench columns but one)
    solve_k = factorize_spd(Mk, backend=backend, max_memory_gb=st.get("max_memory_gb"), stats=st,
                            single_precision=True)

    def solve(q):  # M⁻¹q; with xyz, M = I3 ⊗ 2Q_ff: one k x k solve, three columns
        return solve_k(q) if d is not None else solve_k(q.reshape(-1, 3)).reshape(-1)

    def mult(q):  # M q
        return Mk @ q if d is not None else (Mk @ q.reshape(-1, 3)).reshape(-1)
    if stats is not None:
        stats["factorizations"] = stats.get("factorizations", 0) + 1
    hist: list = []
    prev: dict = {}

    def expand(step):  # free variables (coordinates, or displacements along d) -> (k, 3)
        return step.reshape(-1, 3) if d is None else step[:, None] * d

    def candidates(X, g, it):
        if prev:
            sv = prev["s"]  # the accepted step, in the free variables
            y = g - prev["g"]
            sy = float(sv @ y)
            if sy > 1e-12 * float(np.linalg.norm(sv) * np.linalg.norm(y)):
                hist.append((sv, y, 1.0 / sy))
                if len(hist) > memory:
                    hist.pop(0)
        prev["g"] = g
        q = g.copy()
        alphas = []
        for sv, y, rho in reversed(hist):  # the two-loop recursion over the m pairs
            a = rho * float(sv @ q)
            alphas.append(a)
            q -= a * y
        r = solve(q)
        if hist:
            sv, y, rho = hist[-1]
            r *= float(sv @ mult(sv)) * rho  # γ = sᵀMs / sᵀy
        for (sv, y, rho), a in zip(hist, reversed(alphas)):
            b = rho * float(y @ r)
            r += (a - b) * sv
        t = yield "lbfgs", expand(-r)
        if not t:
            hist.clear()
            r = solve(g)
            t = yield "lbfgs", expand(-r)
        if t:
            prev["s"] = -t * r

    return _descent(energy, X, fidx, conv, candidates, max_backtracks, d, start=start)


class _Stop(Exception):
    """Raised by the L-BFGS-B callback when the shared convergence test is met."""


def _bfgs(energy: MESEnergy, X: np.ndarray, free: np.ndarray, conv: Convergence,
          memory: int = 10, d: np.ndarray | None = None):
    fidx = np.nonzero(free)[0]
    E0, _, _, g0, done = _start(energy, X, fidx, d)
    if done is not None:
        return done
    trace, kinds = [E0], []
    floor = _energy_floor(energy)
    base = X.copy()
    cache = {}  # the last evaluation, so the callback does not recompute it

    def place(x):  # free variables -> positions of the free vertices
        return x.reshape(-1, 3) if d is None else base[fidx] + x[:, None] * d

    def fun(x):
        Xn = base.copy()
        Xn[fidx] = place(x)
        E = energy.value(Xn)
        g = energy.gradient(Xn)[fidx]
        g = g.reshape(-1) if d is None else np.einsum("kc,kc->k", g, d)
        cache["x"], cache["E"], cache["g"] = x.copy(), E, g
        return E, g

    x0 = X[fidx].reshape(-1).copy() if d is None else np.zeros(fidx.size)
    st = {"it": 0, "E": E0, "x": x0, "g": g0,
          "reason": "max_iterations", "converged": False}

    def callback(xk):  # called once per L-BFGS-B iteration with the accepted iterate
        x = np.array(xk, dtype=np.float64)
        if "x" in cache and np.array_equal(cache["x"], x):
            E, g = cache["E"], cache["g"]
        else:
            E, g = fun(x)
        rel = (st["E"] - E) / max(abs(st["E"]), 1e-300)
        st["it"] += 1
        st["E"], st["x"], st["g"] = E, x.copy(), float(np.linalg.norm(g))
        trace.append(E)
        kinds.append("lbfgs")
        if E <= floor:
            st["reason"], st["converged"] = "energy_zero", True
        elif st["g"] <= conv.rel_gradient * g0:
            st["reason"], st["converged"] = "rel_gradient", True
        elif rel < conv.rel_decrease:
            st["reason"], st["converged"] = "rel_decrease", True
        elif st["it"] >= conv.max_iterations:
            st["reason"], st["converged"] = "max_iterations", False
        elif conv.deadline is not None and time.perf_counter() > conv.deadline:
            st["reason"], st["converged"] = "time_budget", False
        else:
            return
        raise _Stop

    # scipy's own tests off (ftol, gtol = 0): the shared rule decides in the callback
    try:
        so.minimize(fun, st["x"].copy(), jac=True, method="L-BFGS-B", callback=callback,
                    options={"maxiter": conv.max_iterations + 1, "ftol": 0.0, "gtol": 0.0,
                             "maxfun": 50 * (conv.max_iterations + 1), "maxcor": memory})
    except _Stop:
        pass
    if st["reason"] == "max_iterations" and st["it"] < conv.max_iterations:
        # scipy stopped by itself: its line search found no lower energy (round-off)
        st["reason"] = "no_descent"
        st["converged"] = st["g"] <= 1e-6 * g0
    Xo = base.copy()
    Xo[fidx] = place(st["x"])
    return Xo, st["it"], E0, trace, kinds, g0, st["g"], st["converged"], st["reason"]


_OPTION_KEYS = tuple(f.name for f in fields(OptimizerSettings))


def minimize_kwargs(options) -> dict:
    """The :func:`minimize_mes` arguments an options object carries (the optimizer fields
    of :class:`~dde.fill.FillOptions`, ``ExtendOptions``, ``SmoothOptions``)."""
    return {k: getattr(options, k) for k in _OPTION_KEYS}


def minimize_mes(X0: np.ndarray, UV: np.ndarray, F: np.ndarray, free: np.ndarray, *,
                 method: str = "sqp", weighting: str = "paper",
                 convergence: Convergence = Convergence(), sqp_first_norms: str = "current",
                 backend: str = "superlu", warm_start_sqp_iterations: int = 0,
                 dof: str = "xyz", reuse_factorization: bool = True,
                 bfgs_preconditioner: str = "sqp", max_memory_gb: float | None = None,
                 attachment: tuple | None = None,
                 directions: np.ndarray | None = None, energy=None) -> OptimizeResult:
    """Minimize F(x) of §2.3 over the free vertices; the others stay exactly in place.

    Parameters
    ----------
    X0 : (n, 3) float array, initial 3D positions.
    UV : (n, 2) float array, the parameterization (fixed during the optimization).
    F : (m, 3) int array, faces counter-clockwise in ``UV``.
    free : indices or ``(n,)`` mask of the vertices to optimize.
    method : ``"sqp"``, ``"newton"`` or ``"bfgs"`` (see the module docstring).
    weighting : ``"paper"`` or ``"consistent"``, see :mod:`dde.energy`.
    convergence : the shared stopping rule.
    sqp_first_norms : ``"current"`` or ``"one"``, SQP only.
    backend : sparse factorization of :func:`dde.linalg.factorize` (SQP, Newton).
    dof : ``"xyz"``: every free vertex moves in 3D, as in the paper; ``"normal"``: each
        moves along the unit normal of the initial surface at that vertex (one variable
        per vertex).  F's minimum over all 3D positions lets vertices slide tangentially
        and collapse triangles (F depends only on directions, so it does not resist a
        collapse); along the normals the initial guess's parameter-space distribution is
        kept, Newton converges in a handful of iterations, and the triangles stay good.
    energy : optional prebuilt :class:`~dde.energy.MESEnergy` over the ``n`` vertices
        (for instance :func:`dde.atlas.atlas_energy`, continuous across chart seams);
        ``UV`` is then not used.
    directions : optional ``(n, 3)`` unit move directions for ``dof="normal"`` (default:
        the vertex normals of ``X0``).
    attachment : optional ``(weights (n,), X_ref (n, 3))``: adds ``Σ w_v ||x_v - X_ref_v||²``
        to F (:class:`dde.energy.AttachedEnergy`), for smoothing.
    bfgs_preconditioner : BFGS only.  ``"sqp"``: L-BFGS preconditioned with the SQP
        matrix at the initial guess, on the shared line search (:func:`_lbfgs`);
        ``"none"``: scipy's L-BFGS-B, unpreconditioned (thousands of iterations on a
        large hole; kept for comparison).
    reuse_factorization : Newton and SQP.  After the first factorization, solve every
        later system (Newton's exact Hessian, SQP's ``2Q_ff``) by conjugate gradients
        preconditioned with the last factorization, refactorizing only when they do not
        converge within 20 iterations: the matrices are unchanged and the steps are the
        same to the solve tolerance (Newton: the forcing term ``min(1e-2, |g|/|g_0|)``;
        SQP: 1e-4), but most iterations cost a few triangular solves instead of a
        factorization.  Systems whose banded factorization is cheap (below
        :data:`REUSE_MIN_FACTOR_FLOPS`, a few hundred unknowns) are factorized every time
        anyway, which measured faster there.  ``False`` factorizes every system.
    warm_start_sqp_iterations : for Newton and BFGS, first run up to this many SQP
        iterations (a count).  F is not convex: from the initial guess of a large hole,
        Newton and BFGS can fall into a basin with collapsed triangles that SQP's
        conservative model avoids (measured on the base of ``demosthenes_bust.obj``).
    max_memory_gb : the resource guard: a sparse factorization whose memory estimate
        (:func:`dde.linalg.factor_memory_estimate`) is above this many GB raises
        :class:`~dde.errors.ResourceError` before it starts (``None``: no limit).

    Returns
    -------
    OptimizeResult, with ``X`` bit-identical to ``X0`` on the fixed vertices;
    ``energy_trace`` holds F at the initial guess and after every accepted iteration
    (non-increasing).

    Raises
    ------
    OptimizationError
        when a solve fails or the result is not finite, or when a parameter-space
        triangle next to a free vertex has zero area (no Jacobian, Eq. 5).
    ResourceError
        when a factorization's memory estimate is above ``max_memory_gb``.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if bfgs_preconditioner not in ("sqp", "none"):
        raise ValueError(f"bfgs_preconditioner must be 'sqp' or 'none', got {bfgs_preconditioner!r}")
    t0 = time.perf_counter()
    X = np.array(checked_mesh(X0, F, "minimize_mes", values={"UV": (UV if energy is None else None, 2)})[0],
                 dtype=np.float64, copy=True)
    n = X.shape[0]
    free = as_mask(free, n)
    energy = MESEnergy.build(UV, F, weighting=weighting, free=free) if energy is None else energy
    bad = ~(np.isfinite(energy.alpha).all(axis=1) & np.isfinite(energy.beta).all(axis=1) & np.isfinite(energy.weight))
    if bad.any():  # a zero-area parameter-space triangle next to a free vertex: no Jacobian (Eq. 5)
        raise OptimizationError(f"{int(bad.sum())} edges around the free vertices have a degenerate "
                                "parameter-space triangle (zero area): the energy is not defined there")
    if attachment is not None:
        energy = AttachedEnergy.attach(energy, attachment[0], attachment[1])
    if dof not in DOFS:
        raise ValueError(f"dof must be one of {DOFS}, got {dof!r}")
    if dof == "normal":
        D = vertex_normals(X, F) if directions is None else np.asarray(directions, dtype=np.float64)
        Df = D[free]
        nD = np.linalg.norm(Df, axis=1, keepdims=True)
        d = Df / np.maximum(nD, 1e-300)
        d[nD[:, 0] == 0] = 0.0
        if not np.all(np.linalg.norm(d, axis=1) > 0.5):
            raise OptimizationError("a free vertex has no normal (degenerate initial surface)")
    else:
        d = None
    warm = None
    stats = {"factorizations": 0, "cg_iterations": 0, "max_memory_gb": max_memory_gb, "memory_estimate_mb": 0.0}
    # with an SQP warm start, Newton's first systems are solved by CG preconditioned with
    # the warm start's factorization of 2Q_ff (the paper's approximation of ∇²F), and
    # both stop on the gradient relative to the initial guess
    lin, g_ref, start = None, None, None
    fv = _FreeVariables(energy, np.nonzero(free)[0], d)
    if method != "sqp" and warm_start_sqp_iterations > 0:
        wc = Convergence(rel_decrease=convergence.rel_decrease, rel_gradient=convergence.rel_gradient,
                         max_iterations=int(warm_start_sqp_iterations), deadline=convergence.deadline)
        lin = _ReusedFactorization(backend, stats, enabled=reuse_factorization)
        end: dict = {}
        warm = _sqp(energy, X, free, wc, sqp_first_norms, backend, d=d, stats=stats,
                    reuse_factorization=reuse_factorization, lin=lin, fv=fv, end=end)
        # the method goes on from F and ∇F where the warm start stopped
        X, g_ref, start = warm[0], warm[5], (end["E"], end["G"])
    if method == "sqp":
        out = _sqp(energy, X, free, convergence, sqp_first_norms, backend, d=d, stats=stats,
                   reuse_factorization=reuse_factorization, fv=fv)
    elif method == "newton":
        out = _newton(energy, X, free, convergence, backend, d=d, stats=stats,
                      reuse_factorization=reuse_factorization, lin=lin, g_ref=g_ref, fv=fv, start=start)
    else:
        if bfgs_preconditioner == "sqp":
            out = _lbfgs(energy, X, free, convergence, backend, d=d, stats=stats, fv=fv, start=start)
        else:
            out = _bfgs(energy, X, free, convergence, d=d)
    X, it, E0, trace, kinds, g0, g1, conv, reason = out
    if warm is not None:  # one trace from the initial guess; gradients relative to it
        it, E0, g0 = it + warm[1], warm[2], warm[5]
        trace = list(warm[3]) + list(trace[1:])
        kinds = list(warm[4]) + list(kinds)
    if not np.all(np.isfinite(X)):
        raise OptimizationError(f"{method} produced non-finite positions")
    X[~free] = X0[~free]
    return OptimizeResult(X=X, method=method, iterations=it, energy_initial=E0,
                          energy_final=trace[-1], energy_trace=trace, gradient_initial=g0,
                          gradient_final=g1, converged=conv, stop_reason=reason,
                          seconds=time.perf_counter() - t0, step_kinds=kinds,
                          factorizations=stats["factorizations"],
                          cg_iterations=stats["cg_iterations"],
                          memory_estimate_mb=float(stats["memory_estimate_mb"]))
