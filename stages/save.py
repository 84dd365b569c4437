"""Stage *save*: write the repaired mesh into the run directory, atomically.

The file is named after the input (``<stem><suffix>.<format>``).  The input is never
overwritten: a destination that resolves to the input path is refused.
"""
from __future__ import annotations

from pathlib import Path

from dde.errors import OutputError
from .io import sha256, write_mesh
from .state import MeshState


def run(state: MeshState, cfg, *, out_dir: Path) -> MeshState:
    name = f"{state.path.stem}{cfg.suffix}.{cfg.format}"
    dest = Path(out_dir) / name
    if dest.resolve() == state.path.resolve():
        raise OutputError("refusing to overwrite the input file", str(dest))
    write_mesh(dest, state.V, state.F, state.colors if cfg.write_colors else None,
               state.normals if cfg.write_normals else None, ascii=bool(cfg.ascii))
    state.outputs["mesh"] = dest
    state.report["output"] = {
        "path": str(dest),
        "sha256": sha256(dest),
        "vertices": int(state.V.shape[0]),
        "faces": int(state.F.shape[0]),
        "boundary_loops": state.report.get("metrics", {}).get("topology", {}).get("boundary_loops"),
        "edge_manifold": state.report.get("metrics", {}).get("topology", {}).get("edge_manifold"),
    }
    return state
