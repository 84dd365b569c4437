"""Shared fixtures: composed configs, the demo scan and the shared data folder."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data"
SHARED = Path(os.environ.get("DDE_SHARED_DATA", ROOT.parent / "shared" / "data"))


def shared(name: str) -> Path:
    """Path of a scan in ../shared/data, or skip the test saying why."""
    p = SHARED / name
    if not p.exists():
        pytest.skip(f"{p} is not available (the larger scans live in ../shared/data, "
                    "which a user's clone does not have; CI has it)")
    return p


def compose(overrides: list[str] | None = None):
    """The pipeline config as the CLI composes it (pipeline.yaml + configs/)."""
    from hydra import compose as hcompose, initialize_config_dir
    from stages.cli import CONFIG_DIR, register_resolvers

    register_resolvers()
    with initialize_config_dir(config_dir=str(ROOT), version_base="1.3"):
        return hcompose("pipeline", overrides=[f"hydra.searchpath=[file://{CONFIG_DIR}]"] + list(overrides or []))


def run(input_path, tmp_path, overrides: list[str] | None = None) -> dict:
    from stages.pipeline import run_pipeline

    cfg = compose([f"input={input_path}"] + list(overrides or []))
    return run_pipeline(cfg, tmp_path)


def grid(nu: int, nv: int, hu: float = 1.0, hv: float = 1.0):
    """A regular nu x nv vertex grid in parameter space, split into triangles."""
    u, v = np.meshgrid(np.arange(nu) * hu, np.arange(nv) * hv, indexing="ij")
    UV = np.c_[u.ravel(), v.ravel()]
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
    a = (i * nv + j).ravel()
    b = ((i + 1) * nv + j).ravel()
    c = ((i + 1) * nv + j + 1).ravel()
    d = (i * nv + j + 1).ravel()
    F = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    return UV, F


def disc(radius: float = 1.0, max_area: float = 0.002, segments: int = 80):
    """A Delaunay-refined disc in the plane: (UV (n,2), F (m,3)) counter-clockwise."""
    import triangle as tr

    th = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    P = radius * np.c_[np.cos(th), np.sin(th)]
    S = np.c_[np.arange(segments), (np.arange(segments) + 1) % segments]
    out = tr.triangulate({"vertices": P, "segments": S}, f"pqa{max_area}Q")
    return np.asarray(out["vertices"], float), np.asarray(out["triangles"], np.int64)


def cut(UV_or_V: np.ndarray, F: np.ndarray, keep_face: np.ndarray):
    """Keep the faces ``keep_face``, drop unreferenced vertices; returns (P, F, old_ids)."""
    F = F[keep_face]
    used = np.unique(F)
    m = -np.ones(UV_or_V.shape[0], dtype=np.int64)
    m[used] = np.arange(used.size)
    return UV_or_V[used], m[F], used


def largest_part(V: np.ndarray, F: np.ndarray, keep_face: np.ndarray):
    """Keep the faces ``keep_face``, then only their largest connected part, with the
    unreferenced vertices dropped; returns (V, F)."""
    from dde.topology import face_components
    F = F[keep_face]
    _, lab = face_components(F, len(V))
    P, F2, _ = cut(V, F, lab == np.argmax(np.bincount(lab)))
    return P, F2


@pytest.fixture
def demo_scan() -> Path:
    return DATA / "bunny_5k_holes.ply"
