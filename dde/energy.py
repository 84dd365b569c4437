"""The discrete minimal-energy-surface (MES) energy of Lévy 2003, §2.3.

For an interior edge ``e = (i, j)`` shared by triangles ``T`` (which holds the
half-edge ``i -> j``) and ``T'`` (which holds ``j -> i``), with the opposite vertices
``k`` in ``T`` and ``l`` in ``T'``::

    w2(e) = (v_i - v_j, u_j - u_i)                 (paper, below Eq. in §2.3)
    a_e   = J_T  w2(e),   b_e = J_T' w2(e)        (J_T: Eq. 5, the Jacobian of the
                                                    piecewise-linear map (u,v) -> x)
    F(x)  = 1/(6 δ) Σ_e  ω_e || a_e/|a_e| - b_e/|b_e| ||²,     δ = 1

with ``ω_e = 1 / (A(T) + A(T'))`` (``weighting="paper"``, exactly §2.3, ``A`` the
unsigned parameter-space area).  Because ``J_T`` is linear in the 3D positions,
``a_e = Σ_p α_ep x_p`` over the four stencil vertices ``(i, j, k, l)``, with
``α_ep = ∇φ_p · w2(e)`` (``∇φ_p`` the parameter-space gradient of the hat function of
vertex ``p`` in ``T``); the same holds for ``b_e`` with ``β``.  All three coordinates
share the coefficients, which is what makes the SQP system of §2.3 one matrix for
x, y and z.

``weighting="consistent"`` uses ``ω_e = 3|e|² / (4 (A(T) + A(T')))`` (``|e|`` the
parameter-space edge length).  The paper's weight makes ``F`` grow like ``1/h²`` under
refinement; this one converges (see ``../shared/NOTES.md``).  It is not the paper's
energy, and is offered so that fills mixing old and refined triangles are not biased.

What this module does not handle: a triangle that is degenerate in 3D makes
``|a_e|`` zero; such norms are clamped to a tiny positive value, so the energy stays
finite but is not meaningful there.  Parameter-space triangles must be
non-degenerate (check them with :func:`dde.parameterize.check_parameterization`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .topology import EdgeStencils, interior_edge_stencils

WEIGHTINGS = ("paper", "consistent")
_TINY = 1e-300


def _dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products of two coordinate-major ``(3, N)`` arrays, ``(N,)``."""
    out = a[0] * b[0]
    out += a[1] * b[1]
    out += a[2] * b[2]
    return out


def as_mask(sel: np.ndarray, n: int) -> np.ndarray:
    """A boolean ``(n,)`` mask from either a mask or an array of indices."""
    sel = np.asarray(sel)
    if sel.dtype == bool:
        if sel.shape != (n,):
            raise ValueError(f"mask has shape {sel.shape}, expected ({n},)")
        return sel
    m = np.zeros(n, dtype=bool)
    m[sel.astype(np.int64)] = True
    return m


def face_gradients(UV: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Parameter-space gradients of the three hat functions of every face.

    Returns
    -------
    G : (m, 3, 2) float array, ``G[f, p]`` = ∇φ_p in face ``f`` (Eq. 5's rows divided
        by ``2 A(T)``, with the signed area so that ``J_T`` is the true Jacobian).
    area : (m,) float array, signed parameter-space area (positive when
        counter-clockwise).
    """
    q = UV[F]  # (m, 3, 2)
    e = q[:, [2, 0, 1]] - q[:, [1, 2, 0]]  # edge opposite to corner p: q[p+2] - q[p+1]
    d1 = q[:, 1] - q[:, 0]
    d2 = q[:, 2] - q[:, 0]
    area2 = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    rot = np.stack([-e[..., 1], e[..., 0]], axis=-1)  # rotate by +90°
    with np.errstate(divide="ignore", invalid="ignore"):
        G = rot / area2[:, None, None]
    return G, 0.5 * area2


def jacobians(V: np.ndarray, UV: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Jacobian ``J_T`` (Eq. 4-5) of the map from parameter space to 3D, per face.

    Returns an ``(m, 3, 2)`` array: column 0 is ∂x/∂u, column 1 is ∂x/∂v.
    """
    G, _ = face_gradients(UV, F)
    return np.einsum("fpc,fpd->fcd", V[F], G)


@dataclass
class MESEnergy:
    """The §2.3 energy of one fixed parameterization, ready to be evaluated many times.

    Build it once per (UV, F) with :meth:`build`; :meth:`value`, :meth:`gradient`,
    :meth:`hessian` and :meth:`sqp_matrix` then cost one pass over the edges.

    With ``free`` given, only the edges whose stencil holds a free vertex are kept:
    the others do not depend on the free vertices, so the energy differs by a
    constant and its derivatives are the same.
    """

    stencils: np.ndarray  # (E, 4) int, i j k l
    alpha: np.ndarray     # (E, 4) coefficients of a_e on the stencil
    beta: np.ndarray      # (E, 4) coefficients of b_e on the stencil
    weight: np.ndarray    # (E,) ω_e / (6 δ)
    n_vertices: int

    @classmethod
    def build(cls, UV: np.ndarray, F: np.ndarray, *, weighting: str = "paper",
              delta: float = 1.0, free: np.ndarray | None = None,
              stencils: EdgeStencils | None = None) -> "MESEnergy":
        UV = np.asarray(UV, dtype=np.float64)
        F = np.asarray(F, dtype=np.int64)
        n = UV.shape[0]
        if weighting not in WEIGHTINGS:
            raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
        st = interior_edge_stencils(F, n) if stencils is None else stencils
        ijkl = st.ijkl
        if free is not None:
            ijkl = ijkl[np.flatnonzero(as_mask(free, n)[ijkl].any(axis=1))]  # indices: faster than a mask
        # α_p = ∇φ_p·w2 in T = (i, j, k) and β_p in T' = (j, i, l), both in counter-
        # clockwise order, from the stencil's parameter-space points alone: as in
        # face_gradients, ∇φ_p = rot90(e_p) / (2 A) with e_p = u_{p+2} - u_{p+1} the edge
        # opposite p, and w2 = rot90(d) with d = u_j - u_i, so α_p = e_p·d / (2 A(T))
        q = UV[ijkl]  # (E, 4, 2): u_i, u_j, u_k, u_l
        d = q[:, 1] - q[:, 0]
        ek = q[:, 2] - q[:, 1]  # u_k - u_j
        el = q[:, 3] - q[:, 0]  # u_l - u_i
        dd = np.einsum("ec,ec->e", d, d)
        dk = np.einsum("ec,ec->e", ek, d)
        dl = np.einsum("ec,ec->e", el, d)
        aT = d[:, 0] * ek[:, 1] - d[:, 1] * ek[:, 0]  # 2 A(T), signed
        aU = d[:, 1] * el[:, 0] - d[:, 0] * el[:, 1]  # 2 A(T'), signed
        E = ijkl.shape[0]
        alpha = np.zeros((E, 4))
        beta = np.zeros((E, 4))
        with np.errstate(divide="ignore", invalid="ignore"):
            # e_i = u_k - u_j, e_j = u_i - u_k, e_k = u_j - u_i in T;
            # e_j = u_l - u_i, e_i = u_j - u_l, e_l = u_i - u_j in T'
            alpha[:, 0] = dk / aT
            alpha[:, 1] = -(dk + dd) / aT
            alpha[:, 2] = dd / aT
            beta[:, 1] = dl / aU
            beta[:, 0] = (dd - dl) / aU
            beta[:, 3] = -dd / aU
            asum = 0.5 * (np.abs(aT) + np.abs(aU))  # A(T) + A(T'), unsigned
            if weighting == "paper":
                w = 1.0 / asum
            else:
                w = 0.75 * dd / asum
        return cls(stencils=ijkl, alpha=alpha, beta=beta, weight=w / (6.0 * delta), n_vertices=n)

    # -- evaluation -----------------------------------------------------------------
    def _maps(self):
        """``(M, Mᵀ, ω2)``: the linear map ``x -> (a, b)`` as one sparse ``(2E, n)``
        matrix (rows ``α_e`` for ``a``, then rows ``β_e`` for ``b``, on the stencil), its
        transpose for the gradient's scatter, and the weights ``ω/(6δ)`` repeated for
        both halves; built on first use (after any change of ``stencils``) and kept.
        Stacking ``a`` over ``b`` makes every evaluation one sparse product and one
        pass over ``2E`` rows instead of two of each."""
        m = self.__dict__.get("_maps_cache")
        if m is None or m[3] is not self.stencils:
            E = self.stencils.shape[0]
            # four entries per row (distinct stencil vertices): CSR arrays directly, in
            # the index type scipy would pick (it converts and checks others, at a cost)
            idx = np.int32 if max(8 * E, self.n_vertices) < np.iinfo(np.int32).max else np.int64
            indptr = np.arange(0, 8 * E + 1, 4, dtype=idx)
            cols = np.tile(self.stencils.reshape(-1).astype(idx), 2)
            data = np.concatenate([self.alpha.reshape(-1), self.beta.reshape(-1)])
            M = sp.csr_matrix((data, cols, indptr), shape=(2 * E, self.n_vertices))
            w2 = np.tile(self.weight, 2)
            m = (M, M.T, w2, self.stencils, 2.0 * w2)  # transpose: a CSC view, no copy
            self.__dict__["_maps_cache"] = m
        return m[:3]

    def _state(self, X: np.ndarray):
        """``(c, |c|, ĉ, â - b̂)`` at ``X`` with ``c = (a; b)`` stacked, coordinate-major:
        ``(3, 2E)``, ``(2E,)``, ``(3, 2E)`` and ``(3, E)`` (every elementwise operation
        then runs over ``2E`` contiguous values, not ``2E`` rows of 3: 2-4 times faster).
        The last evaluation is kept (with a copy of ``X``, compared exactly), since an
        optimizer asks for the value, the gradient and the Hessian at the same point in
        turn."""
        c = self.__dict__.get("_last")
        if c is not None and c[0].shape == X.shape and (c[0] == X).all():  # np.array_equal, without its overhead
            return c[1]
        M, _, _ = self._maps()
        ab = np.ascontiguousarray((M @ X).T)
        nab = np.sqrt(_dot3(ab, ab))
        np.maximum(nab, _TINY, out=nab)
        u = ab / nab
        E = self.stencils.shape[0]
        out = (ab, nab, u, u[:, :E] - u[:, E:])
        self.__dict__["_last"] = (np.array(X, dtype=np.float64, copy=True), out)
        return out

    def _stacked_t(self, X: np.ndarray):
        """``(c, |c|, ĉ)`` of :meth:`_state`."""
        return self._state(X)[:3]

    def _stacked(self, X: np.ndarray):
        """:meth:`_stacked_t` as ``(2E, 3)``, ``(2E,)`` and ``(2E, 3)`` arrays (views)."""
        ab, nab, u = self._stacked_t(X)
        return ab.T, nab, u.T

    def _ab(self, X: np.ndarray):
        """``a_e``, ``b_e`` and their norms at ``X`` (views of :meth:`_stacked`)."""
        ab, nab, _ = self._stacked(X)
        E = self.stencils.shape[0]
        return ab[:E], ab[E:], nab[:E], nab[E:]

    def _units(self, X: np.ndarray):
        """The unit vectors ``â_e``, ``b̂_e`` at ``X`` (views of :meth:`_stacked`)."""
        _, _, u = self._stacked(X)
        E = self.stencils.shape[0]
        return u[:E], u[E:]

    def terms(self, X: np.ndarray) -> np.ndarray:
        """Per-edge contributions ``ω_e/(6δ) ||â - b̂||²``, shape ``(E,)``."""
        diff = self._state(X)[3]
        return self.weight * _dot3(diff, diff)

    def value(self, X: np.ndarray) -> float:
        """F(x) of §2.3 (restricted to the kept edges)."""
        return float(self.terms(X).sum())

    def _step_change(self, X: np.ndarray, dx: np.ndarray):
        """The decrease of the step whose stacked change is ``dx`` (``(3, 2E)``), and
        ``(c', |c'|, d, δd)`` at the moved point (``d = â - b̂`` before the step, ``δd``
        its change), for :meth:`decrease` and :meth:`trial`."""
        x, nx, u, d = self._state(X)
        E = self.stencils.shape[0]
        x2 = x + dx
        nx2 = np.sqrt(_dot3(x2, x2))
        np.maximum(nx2, _TINY, out=nx2)
        tmp = x + x2
        dn = _dot3(tmp, dx)
        dn /= nx + nx2  # |x'| - |x|
        du = np.multiply(u, dn, out=tmp)
        np.subtract(dx, du, out=du)
        du /= nx2  # x̂' - x̂
        dd = du[:, :E] - du[:, E:]
        s = 2.0 * d
        s += dd
        dE = float(self.weight @ _dot3(dd, s))
        return dE, x2, nx2, d, dd

    def decrease(self, X: np.ndarray, S: np.ndarray) -> float:
        """``F(X + S) - F(X)``, computed without the cancellation of the subtraction.

        Near a minimum the decrease of a step is below the round-off of ``F`` itself
        (about 1e-16 F), so comparing two values of F stalls every line search.  Here
        the change of every unit vector is formed from ``δa = Σ α_p S_p`` directly:
        ``|a'| - |a| = (2a·δa + |δa|²) / (|a| + |a'|)`` and
        ``â' - â = (δa - â (|a'| - |a|)) / |a'|``, then
        ``ΔF = Σ ω (δd)·(2d + δd)`` with ``d = â - b̂``, accurate relative to ΔF.
        ``a`` and ``b`` are handled together, stacked (:meth:`_stacked_t`).
        """
        M, _, _ = self._maps()
        return self._step_change(X, np.ascontiguousarray((M @ S).T))[0]

    def _scatter(self, MT, u: np.ndarray, nab: np.ndarray, diff: np.ndarray) -> np.ndarray:
        """``MT @ g`` with ``g`` the derivative of every edge term with respect to ``a``
        and ``b`` (stacked, ``(3, 2E)``) from the units ``u``, the norms and ``diff = â - b̂``:
        d||â-b̂||²/da = 2 (I - ââᵀ)(â - b̂)/|a| ;  d/db = 2 (I - b̂b̂ᵀ)(b̂ - â)/|b|."""
        self._maps()
        w4 = self.__dict__["_maps_cache"][4]  # 2ω/(6δ), for a and for b
        E = self.stencils.shape[0]
        g = np.empty_like(u)
        ga, gb, ua, ub = g[:, :E], g[:, E:], u[:, :E], u[:, E:]
        np.multiply(ua, _dot3(ua, diff), out=ga)
        np.subtract(diff, ga, out=ga)  # (I - ââᵀ)(â - b̂)
        np.multiply(ub, _dot3(ub, diff), out=gb)
        gb -= diff                     # (I - b̂b̂ᵀ)(b̂ - â)
        g *= w4 / nab
        return MT @ g.T  # Σ_e α_ep ga_e + β_ep gb_e onto the stencil vertices

    def gradient(self, X: np.ndarray) -> np.ndarray:
        """∇F with respect to the 3D positions, shape ``(n, 3)``."""
        _, nab, u, diff = self._state(X)
        _, MT, _ = self._maps()
        return self._scatter(MT, u, nab, diff)

    def _free_maps(self, fidx: np.ndarray):
        """``(M_f, M_fᵀ)``: the columns of :meth:`_maps`'s ``M`` of the vertices ``fidx``
        (``(2E, k)`` CSR, and its transpose), so that a step moving only those vertices
        maps to ``δc = M_f s`` without an ``(n, 3)`` array; built on first use per
        ``fidx`` and kept."""
        m = self.__dict__.get("_free_cache")
        if m is None or m[0] is not self.stencils or not np.array_equal(m[1], fidx):
            # the rows of M restricted to the free stencil vertices, as CSR arrays
            # directly (scipy's column slicing M[:, fidx] costs 3-4 times as much)
            E, k = self.stencils.shape[0], fidx.size
            fmap = np.full(self.n_vertices, -1, dtype=np.int64)
            fmap[fidx] = np.arange(k)
            fi = np.tile(fmap[self.stencils].reshape(-1), 2)  # rows alpha_e, then beta_e
            at = np.flatnonzero(fi >= 0)
            idx = np.int32 if max(8 * E, k) < np.iinfo(np.int32).max else np.int64
            indptr = np.zeros(2 * E + 1, dtype=idx)
            np.cumsum(np.bincount(at // 4, minlength=2 * E), out=indptr[1:])  # entries per row
            data = np.concatenate([self.alpha.reshape(-1), self.beta.reshape(-1)])[at]
            Mf = sp.csr_matrix((data, fi[at].astype(idx), indptr), shape=(2 * E, k))
            m = (self.stencils, np.array(fidx, copy=True), Mf, Mf.T)
            self.__dict__["_free_cache"] = m
        return m[2], m[3]

    def trial(self, X: np.ndarray, fidx: np.ndarray, step: np.ndarray):
        """One line-search evaluation, fused: ``(ΔF, X', ∇F_f(X'))`` for the trial point
        ``X' = X + S``, ``S`` equal to ``step`` (``(k, 3)``) on the vertices ``fidx`` and 0
        elsewhere.

        ``ΔF = F(X') - F(X)`` exactly as :meth:`decrease` forms it (no cancellation);
        ``∇F_f(X')`` is :meth:`gradient` at ``X'`` on the rows ``fidx`` (``(k, 3)``),
        computed from the stacked ``c' = c + M_f s`` of the decrease instead of a second
        pass over the edges, and ``c'`` becomes the cached evaluation at ``X'``
        (:meth:`_stacked_t`), so that the value, the gradient or the next trial from
        ``X'`` cost no product with ``M``.  A line search that accepts most first steps
        thus evaluates the edges once per iteration.
        """
        Mf, MfT = self._free_maps(fidx)
        dE, x2, nx2, d, dd = self._step_change(X, np.ascontiguousarray((Mf @ step).T))
        u2 = x2 / nx2
        d2 = dd + d  # â' - b̂'
        Xn = np.array(X, dtype=np.float64, copy=True)
        Xn[fidx] += step
        self.__dict__["_last"] = (Xn.copy(), (x2, nx2, u2, d2))
        return dE, Xn, self._scatter(MfT, u2, nx2, d2)

    def attachment_diagonal(self, fidx: np.ndarray, d: np.ndarray | None) -> np.ndarray | None:
        """Extra diagonal Hessian of the free variables (none for the plain energy; see
        :class:`AttachedEnergy`)."""
        return None

    def _hessian_parts(self, X: np.ndarray):
        """Second derivatives of every edge term with respect to ``a_e`` and ``b_e``:
        ``(Haa, Hab, Hbb)``, each ``(E, 3, 3)``, for ``f = 2 - 2 â·b̂``."""
        _, _, na, nb = self._ab(X)
        ah, bh = self._units(X)
        I = np.eye(3)[None]
        dot = np.einsum("ec,ec->e", ah, bh)
        Pa = I - ah[:, :, None] * ah[:, None, :]
        Pb = I - bh[:, :, None] * bh[:, None, :]
        # ∂f/∂a = -2 Pa b̂/|a|
        Haa = (2.0 / na**2)[:, None, None] * (
            bh[:, :, None] * ah[:, None, :] + ah[:, :, None] * bh[:, None, :]
            + dot[:, None, None] * (I - 3.0 * ah[:, :, None] * ah[:, None, :]))
        Hbb = (2.0 / nb**2)[:, None, None] * (
            ah[:, :, None] * bh[:, None, :] + bh[:, :, None] * ah[:, None, :]
            + dot[:, None, None] * (I - 3.0 * bh[:, :, None] * bh[:, None, :]))
        Hab = -(2.0 / (na * nb))[:, None, None] * np.einsum("eij,ejk->eik", Pa, Pb)
        return Haa, Hab, Hbb

    def edge_hessian_blocks(self, X: np.ndarray) -> np.ndarray:
        """Exact Hessian of every edge term with respect to its 4 stencil vertices.

        Returns an ``(E, 12, 12)`` array, rows and columns ordered ``(vertex p, coord c)``
        as ``3*p + c`` over the stencil ``(i, j, k, l)``.
        """
        Haa, Hab, Hbb = self._hessian_parts(X)
        w = self.weight[:, None, None, None, None]
        al, be = self.alpha, self.beta
        blocks = (al[:, :, None, None, None] * al[:, None, :, None, None] * Haa[:, None, None]
                  + al[:, :, None, None, None] * be[:, None, :, None, None] * Hab[:, None, None]
                  + be[:, :, None, None, None] * al[:, None, :, None, None]
                  * np.swapaxes(Hab, 1, 2)[:, None, None]
                  + be[:, :, None, None, None] * be[:, None, :, None, None] * Hbb[:, None, None])
        blocks = w * blocks  # (E, 4, 4, 3, 3)
        return blocks.transpose(0, 1, 3, 2, 4).reshape(-1, 12, 12)

    def reduced_setup(self, D: np.ndarray, gram: np.ndarray | None = None) -> dict:
        """The parts of :meth:`reduced_hessian_blocks` that depend only on the
        directions ``D`` (``(E, 4, 3)``), edge index last so that every operation of the
        blocks runs over ``E`` contiguous values: ``D`` as ``(3, 4, E)``, ``α`` and ``β``
        as ``(4, E)``, and the Gram matrices ``A_p·A_q / 2``, ``B_p·B_q / 2`` and
        ``A_p·B_q`` (``A_p = α_p D_p``, ``B_p = β_p D_p``), each ``(4, 4, E)``, halved
        where symmetric since the blocks are formed as ``Y + Yᵀ``.  ``gram``: ``D_p·D_q``
        (``(E, 4, 4)``) when the caller has it already."""
        Dt = np.ascontiguousarray(D.transpose(2, 1, 0))  # (3, 4, E)
        if gram is None:  # D_p·D_q, (4, 4, E)
            Gt = Dt[0][:, None] * Dt[0][None]
            Gt += Dt[1][:, None] * Dt[1][None]
            Gt += Dt[2][:, None] * Dt[2][None]
        else:
            Gt = np.ascontiguousarray(gram.transpose(1, 2, 0))
        al = np.ascontiguousarray(self.alpha.T)
        be = np.ascontiguousarray(self.beta.T)
        gaa = al[:, None] * al[None]
        gaa *= Gt
        gaa *= 0.5
        gbb = be[:, None] * be[None]
        gbb *= Gt
        gbb *= 0.5
        gab = al[:, None] * be[None]
        gab *= Gt
        return {"D": Dt, "al": al, "be": be,
                "gaa": gaa, "gbb": gbb, "gab": gab}

    def reduced_hessian_blocks(self, X: np.ndarray, D: np.ndarray,
                               setup: dict | None = None) -> np.ndarray:
        """Hessian blocks for displacements along one direction per stencil vertex.

        ``D`` is ``(E, 4, 3)``: the direction of each stencil vertex (zero for a fixed
        one).  Returns ``(E, 4, 4)`` with ``R_pq = D_pᵀ B_pq D_q`` (``B`` the blocks of
        :meth:`edge_hessian_blocks`), without forming any 3×3 or 12×12 matrix.  With
        ``A_p = α_p D_p`` and ``B_p = β_p D_p`` (``a = Σ α_p x_p``), ``c = â·b̂``, and the
        second derivatives of :meth:`_hessian_parts`, ``Hab = -2/(|a||b|) (I - ââᵀ)(I - b̂b̂ᵀ)``:

            A_pᵀ Haa A_q = 2/|a|² ((A_p·b̂)(A_q·â) + (A_p·â)(A_q·b̂) + c (A_p·A_q - 3 (A_p·â)(A_q·â)))
            B_pᵀ Hbb B_q = 2/|b|² ((B_p·â)(B_q·b̂) + (B_p·b̂)(B_q·â) + c (B_p·B_q - 3 (B_p·b̂)(B_q·b̂)))
            A_pᵀ Hab B_q = -2/(|a||b|) (A_p·B_q - (A_p·â)(B_q·â) - (A_p·b̂)(B_q·b̂) + c (A_p·â)(B_q·b̂))

        and ``R = ω (Raa + Rab + Rabᵀ + Rbb)``.  Every term is an outer product of two of
        the vectors ``A·â``, ``A·b̂``, ``B·â``, ``B·b̂`` over the stencil, or a Gram matrix
        ``A_p·A_q`` etc. (precomputed once by :meth:`reduced_setup`), so ``R = Y + Yᵀ``
        with ``Y = p0 m0ᵀ + p3 m3ᵀ`` plus the Gram terms; ``ω`` is folded into the
        coefficients.  Computed edge index last (``(4, E)``, ``(4, 4, E)``: contiguous
        runs over the edges, 2-3 times faster than per-edge small matrices on the
        systems of a hole fill), returned as an ``(E, 4, 4)`` view.
        """
        S = self.reduced_setup(D) if setup is None else setup
        _, nab, u = self._stacked_t(X)  # (2E,), (3, 2E)
        E = self.stencils.shape[0]
        na, nb, ah, bh = nab[:E], nab[E:], u[:, :E], u[:, E:]
        c = _dot3(ah, bh)
        Dt = S["D"]  # (3, 4, E)
        ua = Dt[0] * ah[0]
        ua += Dt[1] * ah[1]
        ua += Dt[2] * ah[2]
        ub = Dt[0] * bh[0]
        ub += Dt[1] * bh[1]
        ub += Dt[2] * bh[2]
        al, be = S["al"], S["be"]
        p0, p1, p2, p3 = al * ua, al * ub, be * ua, be * ub  # A·â, A·b̂, B·â, B·b̂, each (4, E)
        w2 = 2.0 * self.weight
        ka, kb, kab = w2 / (na * na), w2 / (nb * nb), -w2 / (na * nb)
        # the outer products of the formulas gathered as sym(p0 m0ᵀ + p3 m3ᵀ)
        c15 = 1.5 * c
        m0 = p1 - c15 * p0
        m0 *= ka
        t = c * p3
        t -= p2
        t *= kab
        m0 += t
        m3 = p2 - c15 * p3
        m3 *= kb
        m3 -= kab * p1
        Y = p0[:, None] * m0[None]
        Y += p3[:, None] * m3[None]
        # and the Gram terms c ka (A_p·A_q) + c kb (B_p·B_q) + kab (A_p·B_q + B_p·A_q)
        Y += (c * ka) * S["gaa"]
        Y += (c * kb) * S["gbb"]
        Y += kab * S["gab"]
        R = Y + Y.transpose(1, 0, 2)
        return R.transpose(2, 0, 1)

    def hessian(self, X: np.ndarray, blocks: np.ndarray | None = None) -> sp.csr_matrix:
        """Exact sparse Hessian, ``(3n, 3n)``, variables ordered ``3*v + c``."""
        B = self.edge_hessian_blocks(X) if blocks is None else blocks
        dof = (3 * self.stencils[:, :, None] + np.arange(3)[None, None]).reshape(-1, 12)
        rows = np.repeat(dof, 12, axis=1).reshape(-1)
        cols = np.tile(dof, (1, 12)).reshape(-1)
        n3 = 3 * self.n_vertices
        return sp.csr_matrix((B.reshape(-1), (rows, cols)), shape=(n3, n3))

    def sqp_matrix(self, X: np.ndarray | None = None) -> sp.csr_matrix:
        """The SQP quadratic form of §2.3, one ``(n, n)`` matrix for x, y and z.

        With the norms ``|a_e|`` and ``|b_e|`` frozen at their values in ``X`` (or at 1
        when ``X`` is None, the paper's first iteration), the energy is
        ``Σ_c X[:,c]ᵀ Q X[:,c]`` with ``Q = Rᵀ diag(ω/(6δ)) R`` and row ``e`` of ``R`` equal to
        ``α_e/|a_e| - β_e/|b_e|`` on the stencil.
        """
        E = self.stencils.shape[0]
        if X is None:
            na = np.ones(E)
            nb = np.ones(E)
        else:
            _, _, na, nb = self._ab(X)
        coef = self.alpha / na[:, None] - self.beta / nb[:, None]
        R = sp.csr_matrix((coef.reshape(-1), (np.repeat(np.arange(E), 4), self.stencils.reshape(-1))),
                          shape=(E, self.n_vertices))
        return (R.T @ sp.diags(self.weight) @ R).tocsr()


def mes_energy(V: np.ndarray, UV: np.ndarray, F: np.ndarray, *, weighting: str = "paper") -> float:
    """MES energy F(x) of Lévy 2003, §2.3, over all interior edges of ``(V, F)``.

    Parameters
    ----------
    V : (n, 3) float array, 3D positions.
    UV : (n, 2) float array, parameter-space positions (the parameterization).
    F : (m, 3) int array, faces; counter-clockwise in parameter space.
    weighting : ``"paper"`` (default, exactly §2.3) or ``"consistent"``.

    Returns
    -------
    float. It is 0 when ``V`` is an affine image of ``UV`` and positive otherwise,
    also on a plane whose parameterization is not affine.

    Example
    -------
    >>> import numpy as np
    >>> UV = np.array([[0., 0], [1, 0], [0, 1], [1, 1]]); F = np.array([[0, 1, 2], [2, 1, 3]])
    >>> V = np.c_[UV, np.zeros(4)]
    >>> mes_energy(V, UV, F)
    0.0
    """
    V = np.asarray(V, dtype=np.float64)
    return MESEnergy.build(UV, F, weighting=weighting).value(V)


def mes_gradient(V: np.ndarray, UV: np.ndarray, F: np.ndarray, *, weighting: str = "paper") -> np.ndarray:
    """Gradient of :func:`mes_energy` with respect to ``V``, shape ``(n, 3)``."""
    V = np.asarray(V, dtype=np.float64)
    return MESEnergy.build(UV, F, weighting=weighting).gradient(V)


def mes_hessian(V: np.ndarray, UV: np.ndarray, F: np.ndarray, *, weighting: str = "paper") -> sp.csr_matrix:
    """Exact Hessian of :func:`mes_energy`, sparse ``(3n, 3n)``, variables ``3*v + c``."""
    V = np.asarray(V, dtype=np.float64)
    return MESEnergy.build(UV, F, weighting=weighting).hessian(V)


@dataclass
class AttachedEnergy(MESEnergy):
    """The §2.3 energy plus a data-attachment term ``Σ_v w_v ||x_v - x̄_v||²``.

    Used by smoothing (DDE as a low-pass filter, §1.2): the MES term smooths, the
    attachment pulls every vertex toward its input position ``x̄`` with weight ``w_v``
    (model-units⁻² × energy units), so noise is filtered without flattening the
    features.  Value, gradient and :meth:`decrease` include the term; the optimizers add
    its Hessian, ``2 w_v`` on the diagonal, through :meth:`attachment_diagonal`.
    """

    attach_w: np.ndarray | None = None   # (n,) weights
    attach_X: np.ndarray | None = None   # (n, 3) input positions

    @classmethod
    def attach(cls, energy: MESEnergy, weights: np.ndarray, X_ref: np.ndarray) -> "AttachedEnergy":
        w = np.asarray(weights, dtype=np.float64).reshape(-1)
        Xr = np.asarray(X_ref, dtype=np.float64)
        if w.shape != (energy.n_vertices,) or Xr.shape != (energy.n_vertices, 3):
            raise ValueError("attachment weights must be (n,) and positions (n, 3)")
        if not (np.all(np.isfinite(w)) and np.all(w >= 0)):
            raise ValueError("attachment weights must be finite and non-negative")
        return cls(stencils=energy.stencils, alpha=energy.alpha, beta=energy.beta, weight=energy.weight,
                   n_vertices=energy.n_vertices, attach_w=w, attach_X=Xr)

    def value(self, X: np.ndarray) -> float:
        D = X - self.attach_X
        return super().value(X) + float(np.sum(self.attach_w * np.einsum("vc,vc->v", D, D)))

    def decrease(self, X: np.ndarray, S: np.ndarray) -> float:
        D = X - self.attach_X
        return super().decrease(X, S) + float(np.sum(self.attach_w * np.einsum("vc,vc->v", S, 2.0 * D + S)))

    def gradient(self, X: np.ndarray) -> np.ndarray:
        return super().gradient(X) + 2.0 * self.attach_w[:, None] * (X - self.attach_X)

    def trial(self, X: np.ndarray, fidx: np.ndarray, step: np.ndarray):
        dE, Xn, G = super().trial(X, fidx, step)
        w = self.attach_w[fidx][:, None]
        D = X[fidx] - self.attach_X[fidx]
        dE += float(np.sum(w * step * (2.0 * D + step)))
        return dE, Xn, G + 2.0 * w * (Xn[fidx] - self.attach_X[fidx])

    def attachment_diagonal(self, fidx: np.ndarray, d: np.ndarray | None) -> np.ndarray:
        """The attachment's Hessian on the free variables: ``2 w`` per coordinate
        (``(3k,)``), or along unit directions ``d`` one ``2 w`` per vertex (``(k,)``)."""
        w2 = 2.0 * self.attach_w[fidx]
        return np.repeat(w2, 3) if d is None else w2 * np.einsum("kc,kc->k", d, d)
