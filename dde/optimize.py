"""Minimization of the discrete MES energy over the free vertices (paper, step 5, §2.3).

``method="sqp"`` is the paper's SQP iteration: at iteration k the norms ``|J_T w2|``
and ``|J_T' w2|`` are frozen, which turns F into a quadratic form ``Σ_c X_cᵀ Q X_c``
with one sparse SPD matrix ``Q`` shared by x, y and z (see
:meth:`dde.energy.MESEnergy.sqp_matrix`).  As the paper says, ``2Q`` is used as an
approximation of ∇²F: the step solves ``2 Q_ff d = -∇F_f`` with the exact gradient
(one factorization, three right-hand sides), followed by an Armijo backtracking line
search.  With the exact gradient the fixed point is a true stationary point of F, the
same minimum that Newton and BFGS reach; minimizing the frozen quadratic itself would
stop at a point where ∇F ≠ 0 (it ignores the projection in ∂(a/|a|)/∂a).  Every
accepted step lowers F.

The norms are frozen at the current positions, starting from the initial guess (the
paper initializes them to 1 at the first iteration, which discards the initial
guess; ``sqp_first_norms="one"`` restores that behaviour).

All methods share one convergence test (:class:`Convergence`): stop when the relative
energy decrease of an accepted step falls below ``rel_decrease``, or the gradient norm
over the free vertices falls below ``rel_gradient`` times its initial value, or after
``max_iterations`` iterations.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .energy import MESEnergy, as_mask
from .errors import OptimizationError
from .linalg import factorize

METHODS = ("sqp",)


@dataclass(frozen=True)
class Convergence:
    """The stopping rule shared by every optimizer."""

    rel_decrease: float = 1e-7
    rel_gradient: float = 1e-8
    max_iterations: int = 100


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
        }


def _sqp(energy: MESEnergy, X: np.ndarray, free: np.ndarray, conv: Convergence,
         first_norms: str, backend: str, max_backtracks: int = 12):
    fidx = np.nonzero(free)[0]
    E0 = energy.value(X)
    g0 = float(np.linalg.norm(energy.gradient(X)[fidx]))
    trace = [E0]
    E = E0
    it = 0
    reason = "max_iterations"
    converged = False
    if g0 == 0.0 or fidx.size == 0:
        return X, 0, E0, trace, g0, g0, True, "stationary"
    gnorm = g0
    # F is a sum of ω_e ||â-b̂||² with ||â-b̂||² <= 4, so Σω is its natural scale
    floor = 1e-15 * float(np.sum(energy.weight))
    if E0 <= floor:
        return X, 0, E0, trace, g0, g0, True, "energy_zero"
    G = energy.gradient(X)
    while it < conv.max_iterations:
        Q = energy.sqp_matrix(None if (it == 0 and first_norms == "one") else X)
        solve = factorize(2.0 * Q[fidx][:, fidx], backend=backend)
        gf = G[fidx]
        step = -solve(gf)  # three right-hand sides, one factorization
        slope = float(np.sum(gf * step))
        if slope >= 0:  # cannot happen with an SPD model; guard against round-off
            step, slope = -gf, -float(np.sum(gf * gf))
        t = 1.0
        accepted = False
        for _ in range(max_backtracks):  # Armijo backtracking
            Xn = X.copy()
            Xn[fidx] = X[fidx] + t * step
            En = energy.value(Xn)
            if np.isfinite(En) and En <= E + 1e-4 * t * slope:
                accepted = True
                break
            t *= 0.5
        it += 1
        if not accepted:
            reason = "no_descent"
            converged = gnorm <= 1e-6 * g0
            break
        rel = (E - En) / max(abs(E), 1e-300)
        X, E = Xn, En
        trace.append(E)
        G = energy.gradient(X)
        gnorm = float(np.linalg.norm(G[fidx]))
        if E <= floor:
            reason, converged = "energy_zero", True
            break
        if gnorm <= conv.rel_gradient * g0:
            reason, converged = "rel_gradient", True
            break
        if rel < conv.rel_decrease:
            reason, converged = "rel_decrease", True
            break
    return X, it, E0, trace, g0, gnorm, converged, reason


def minimize_mes(X0: np.ndarray, UV: np.ndarray, F: np.ndarray, free: np.ndarray, *,
                 method: str = "sqp", weighting: str = "paper",
                 convergence: Convergence = Convergence(), sqp_first_norms: str = "current",
                 backend: str = "superlu") -> OptimizeResult:
    """Minimize F(x) of §2.3 over the free vertices; the others stay exactly in place.

    Parameters
    ----------
    X0 : (n, 3) float array, initial 3D positions.
    UV : (n, 2) float array, the parameterization (fixed during the optimization).
    F : (m, 3) int array, faces counter-clockwise in ``UV``.
    free : indices or ``(n,)`` mask of the vertices to optimize.
    method : ``"sqp"``.
    weighting : ``"paper"`` or ``"consistent"``, see :mod:`dde.energy`.

    Returns
    -------
    OptimizeResult, with ``X`` bit-identical to ``X0`` on the fixed vertices.

    Raises
    ------
    OptimizationError
        when a solve fails or the result is not finite.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    t0 = time.perf_counter()
    X = np.array(X0, dtype=np.float64, copy=True)
    n = X.shape[0]
    free = as_mask(free, n)
    energy = MESEnergy.build(UV, F, weighting=weighting, free=free)
    X, it, E0, trace, g0, g1, conv, reason = _sqp(
        energy, X, free, convergence, sqp_first_norms, backend)
    if not np.all(np.isfinite(X)):
        raise OptimizationError(f"{method} produced non-finite positions")
    X[~free] = X0[~free]
    return OptimizeResult(X=X, method=method, iterations=it, energy_initial=E0,
                          energy_final=trace[-1], energy_trace=trace, gradient_initial=g0,
                          gradient_final=g1, converged=conv, stop_reason=reason,
                          seconds=time.perf_counter() - t0)
