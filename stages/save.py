"""Stage *save*: write the repaired mesh into the run directory, atomically.

The file is named after the input (``<stem><suffix>.<format>``).  The input is never
overwritten: a destination that resolves to the input path is refused, and so is a
``suffix`` that would take the file out of the run directory (a path separator, ``..``).
A symbolic link already at the destination is replaced by the file, its target is not
written (:func:`stages.io.atomic_path` renames over the link).  A textured
input saved as OBJ is written with its texture coordinates, an MTL and copies of the
images (:func:`stages.texture.write_textured_obj`), and as PLY in MeshLab's textured
layout (:func:`stages.texture.write_textured_ply`); OFF and STL drop the texture
coordinates, which the report says.
"""
from __future__ import annotations

from pathlib import Path

from dde.errors import OutputError
from .io import sha256, write_mesh
from .state import MeshState


def run(state: MeshState, cfg, *, out_dir: Path) -> MeshState:
    fmt = "off" if cfg.format is False else str(cfg.format)  # a config file with a bare `format: off` (YAML 1.1: false)
    name = f"{state.path.stem}{cfg.suffix}.{fmt}"
    if "/" in str(cfg.suffix) or "\\" in str(cfg.suffix) or "/" in fmt or "\\" in fmt:
        raise OutputError(f"save.suffix and save.format must not hold a path separator (got "
                          f"{cfg.suffix!r}, {cfg.format!r}): outputs stay in the run directory", str(out_dir))
    dest = Path(out_dir) / name
    if dest.parent.resolve() != Path(out_dir).resolve():
        raise OutputError("the output would leave the run directory", str(dest))
    if dest.resolve() == state.path.resolve() or (dest.exists() and dest.samefile(state.path)):
        raise OutputError("refusing to overwrite the input file", str(dest))
    tex_note = None
    if state.texture is not None and fmt == "obj" and cfg.get("write_texture", True):
        from .texture import write_textured_obj
        files = write_textured_obj(dest, state.V, state.F, state.texture,
                                   state.normals if cfg.write_normals else None)
        tex_note = {"written": True, "mtl": files["mtl"], "images": files["images"]}
    elif state.texture is not None and fmt == "ply" and cfg.get("write_texture", True):
        from .texture import write_textured_ply
        files = write_textured_ply(dest, state.V, state.F, state.texture,
                                   state.colors if cfg.write_colors else None,
                                   state.normals if cfg.write_normals else None, ascii=bool(cfg.ascii))
        tex_note = {"written": True, "images": files["images"],
                    "layout": "PLY: comment TextureFile, face texcoord (MeshLab's)"}
    else:
        write_mesh(dest, state.V, state.F, state.colors if cfg.write_colors else None,
                   state.normals if cfg.write_normals else None, ascii=bool(cfg.ascii))
        if state.texture is not None:
            tex_note = {"written": False,
                        "note": f"the input is textured; {fmt.upper()} output drops the texture "
                                "coordinates: save=obj or save=ply writes them, with the images"}
    state.outputs["mesh"] = dest
    state.report["output"] = {
        "path": str(dest),
        "sha256": sha256(dest),
        "vertices": int(state.V.shape[0]),
        "faces": int(state.F.shape[0]),
        "boundary_loops": state.report.get("metrics", {}).get("topology", {}).get("boundary_loops"),
        "edge_manifold": state.report.get("metrics", {}).get("topology", {}).get("edge_manifold"),
        "texture": tex_note,
    }
    return state
