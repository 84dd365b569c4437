"""Property-based tests (hypothesis): random height-field meshes with random holes.

Invariants of every fill: no old vertex moves; the output is edge-manifold; the
boundary loops decrease by exactly the number of holes filled; there is no NaN
anywhere; the MES energy never increases over the optimizer's accepted steps.
"""
from __future__ import annotations

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402

from dde.topology import boundary_loops, is_edge_manifold  # noqa: E402
from conftest import compose, largest_part  # noqa: E402


@st.composite
def holed_surfaces(draw):
    n = draw(st.integers(12, 22))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    amp = draw(st.floats(0.0, 0.3))
    jitter = draw(st.floats(0.0, 0.3)) / n
    U = np.c_[u.ravel(), v.ravel()] + jitter * rng.standard_normal((n * n, 2)) * (
        (u.ravel() > 0) & (u.ravel() < 1) & (v.ravel() > 0) & (v.ravel() < 1))[:, None]
    z = amp * np.sin(3 * U[:, 0] + 1.0) * np.cos(2 * U[:, 1])
    V = np.c_[U, z]
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a, b = (i * n + j).ravel(), ((i + 1) * n + j).ravel()
    F = np.r_[np.c_[a, b, b + 1], np.c_[a, b + 1, a + 1]]
    k = draw(st.integers(1, 3))
    c = V[F].mean(axis=1)
    keep = np.ones(len(F), dtype=bool)
    for _ in range(k):  # random round holes away from the border
        p = rng.uniform(0.25, 0.75, 2)
        r = rng.uniform(0.04, 0.12)
        keep &= np.linalg.norm(c[:, :2] - p, axis=1) > r
    return largest_part(V, F, keep)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(holed_surfaces(), st.sampled_from(["newton", "sqp", "bfgs"]))
def test_fill_invariants(surface, method):
    from stages.pipeline import repair_arrays
    V, F = surface
    loops_before = len(boundary_loops(F, len(V)))
    cfg = compose(["input=x.ply", f"optimize={method}", "report_html=false"])
    st_, rep = repair_arrays(V, F, cfg)
    n0 = st_.n_old_vertices
    assert np.array_equal(st_.V[:n0], V)  # no old vertex moves (cleanup keeps this mesh as is)
    assert is_edge_manifold(st_.F)
    assert np.all(np.isfinite(st_.V))
    filled = sum(bool(h["filled"]) for h in rep["holes"])
    assert len(boundary_loops(st_.F, len(st_.V))) == loops_before - filled
    for h in rep["holes"]:
        if h["filled"]:
            tr = np.asarray(h["optimizer"]["energy_trace"])
            if h["parameterization"] in ("dihedral_patch", "centroid_fan"):
                assert tr.size == 0  # a last resort: closed without DDE, nothing optimized
                continue
            assert tr.size and np.all(np.isfinite(tr))
            assert np.all(np.diff(tr) <= 1e-12 * max(abs(tr[0]), 1.0))
