"""A filled hole in a height field, shared by test_skinny.py and test_fairness.py."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from conftest import cut, disc
from dde.fill import FillOptions, fill_holes_in_chart
from dde.topology import boundary_loops


def height(p: np.ndarray) -> np.ndarray:
    return 0.3 * np.sin(1.5 * p[:, 0]) * np.cos(p[:, 1]) + 0.2 * p[:, 0] ** 2


@dataclass
class Case:
    V: np.ndarray      # (n, 3) chart vertices
    F: np.ndarray      # (m, 3) chart faces
    UV: np.ndarray     # (n, 2) chart parameterization
    loop: np.ndarray   # (L,) hole outline
    fill: object       # HoleFill
    Fp: np.ndarray     # new faces into [polygon (0..L-1), new points (L..)]
    n_old_local: int   # old vertices of the local system
    n_old_faces: int   # old faces of the local system (they come first)
    polygon_local: np.ndarray  # (L,) local ids of the outline vertices


def filled_hole(warp: float = 0.0, options: FillOptions = FillOptions(skinny_max_rounds=0, dof="xyz", weighting="paper")) -> Case:
    """Unit disc (80-gon, Triangle ``pqa0.002``), hole of radius 0.35, z = height(x, y).

    The chart's UV is ``p |p|^warp``: ``warp=0`` is the planar projection; ``warp>0``
    compresses the hole in parameter space, so the new triangles (whose uv area is the
    ring's) come out larger in 3D than the old ones: the case step 6 is for.
    """
    P, F = disc(1.0, 0.002)
    keep = np.linalg.norm(P[F].mean(1), axis=1) > 0.35
    P, F, _ = cut(P, F, keep)
    V = np.c_[P, height(P)]
    loop = boundary_loops(F, len(V))[1].vertices
    UV = P * np.linalg.norm(P, axis=1, keepdims=True) ** warp
    _, (r,) = fill_holes_in_chart(V, F, [loop], UV=UV, options=options)
    n, L, k = len(V), len(loop), len(r.points)
    mp = np.full(n + k, -1)
    mp[loop] = np.arange(L)
    mp[n:] = L + np.arange(k)
    nl = len(r.local_vertices)
    return Case(V=V, F=F, UV=UV, loop=loop, fill=r, Fp=mp[r.faces], n_old_local=nl,
                n_old_faces=len(r.local_faces) - len(r.faces),
                polygon_local=np.searchsorted(r.local_vertices, loop))


def height_error(X: np.ndarray) -> float:
    """Max vertical distance of points ``(k, 3)`` to the height field."""
    return float(np.max(np.abs(X[:, 2] - height(X))))
