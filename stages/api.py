"""The stage as a Python API, for Open3D reconstruction pipelines.

    import open3d as o3d
    from stages.api import repair
    mesh = o3d.io.read_triangle_mesh("poisson.ply")          # or any TriangleMesh in memory
    repaired, report = repair(mesh, ["extrapolate=offset"])  # the CLI's overrides
    o3d.visualization.draw_geometries([repaired])

:func:`repair` takes an ``open3d.geometry.TriangleMesh`` (legacy) or an
``open3d.t.geometry.TriangleMesh`` (tensor; converted to legacy), runs the in-memory
stages of ``pipeline.yaml`` (cleanup ... metrics) with the given overrides and returns
the repaired mesh (vertex colours and normals kept when the input has them) and the
report as a dict.  Nothing is written unless ``output_dir`` is given; then the run
directory gets what the CLI writes (mesh, report.json, manifest, metrics.csv,
report.html).  The result is the CLI's on the same input and config.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from dde.errors import InputError


def compose_config(overrides=()):
    """The pipeline config as the CLI composes it (``pipeline.yaml`` + ``configs/``)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from .cli import CONFIG_DIR, ROOT, register_resolvers

    register_resolvers()
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(ROOT), version_base="1.3"):
        return compose("pipeline", overrides=[f"hydra.searchpath=[file://{CONFIG_DIR}]"] + list(overrides))


def _arrays(mesh, name: str = "mesh"):
    import open3d as o3d
    if isinstance(mesh, o3d.t.geometry.TriangleMesh):
        mesh = mesh.to_legacy()
    if not isinstance(mesh, o3d.geometry.TriangleMesh):
        raise InputError(f"repair() takes an open3d TriangleMesh, got {type(mesh).__name__}")
    V = np.asarray(mesh.vertices, dtype=np.float64).copy()
    F = np.asarray(mesh.triangles, dtype=np.int64).copy()
    C = np.asarray(mesh.vertex_colors, dtype=np.float64).copy() if mesh.has_vertex_colors() else None
    N = np.asarray(mesh.vertex_normals, dtype=np.float64).copy() if mesh.has_vertex_normals() else None
    from .io import checked_arrays
    # no faces or vertices, NaN or Inf, indices out of range (Open3D keeps what it is given)
    return checked_arrays(V, F, name, C if C is not None and len(C) == len(V) else None,
                          N if N is not None and len(N) == len(V) else None)


def repair(mesh, overrides=(), *, output_dir: str | Path | None = None, name: str = "mesh"):
    """Repair an Open3D mesh; returns ``(open3d.geometry.TriangleMesh, report)``.

    ``overrides`` are the CLI's (``["fill.min_angle_deg=25", "extrapolate=offset"]``).
    With ``output_dir``, the mesh is saved there as ``<name>.ply`` and the full run is
    written by the same code as the CLI (:func:`stages.pipeline.run_pipeline`).
    """
    from .io import to_o3d, write_mesh
    from .pipeline import repair_arrays, run_pipeline

    V, F, C, N = _arrays(mesh, name)
    if output_dir is not None:
        out = Path(output_dir)
        out.mkdir(parents=True, exist_ok=True)
        src = out / f".{name}_input.ply"
        write_mesh(src, V, F, C, N)
        cfg = compose_config([f"input={src}", *overrides])
        report = run_pipeline(cfg, out)
        from .io import read_mesh
        V2, F2, C2, N2 = read_mesh(report["output"]["path"])
        return to_o3d(V2, F2, C2, N2), report
    cfg = compose_config(["input=" + name, *overrides])
    state, report = repair_arrays(V, F, cfg, colors=C, normals=N, name=name)
    return to_o3d(state.V, state.F, state.colors, state.normals), report
