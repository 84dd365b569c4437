"""Stage *load*: read the input mesh (PLY, OBJ, OFF, STL) with Open3D."""
from __future__ import annotations

from pathlib import Path

from .io import read_mesh_textured, sha256
from .state import MeshState
from dde.topology import topology_summary


def run(state: MeshState | None, cfg, *, path: str) -> MeshState:
    p = Path(path)
    notes: dict = {}
    V, F, colors, normals, texture = read_mesh_textured(p, notes)
    st = MeshState(path=p, V=V, F=F, colors=colors, normals=normals, texture=texture)
    try:
        topo = topology_summary(F, V.shape[0]).as_dict()
    except Exception:  # a malformed input is cleaned next; its loops are counted then
        topo = {}
    st.report["input"] = {
        "path": str(p),
        "sha256": sha256(p),
        "vertices": int(V.shape[0]),
        "faces": int(F.shape[0]),
        "boundary_loops": topo.get("boundary_loops"),
        "has_colors": colors is not None,
        "has_normals": normals is not None,
        "has_texture": texture is not None,
        "texture_images": [str(x) for m in (texture.materials if texture else []) for x in m.images.values()],
        "topology": topo,
        "bbox_diagonal": st.diag,
        **({"read": notes} if notes else {}),
    }
    if notes.get("stl_reader"):
        st.report.setdefault("warnings", []).append(f"{p.name}: {notes['stl_reader'].split(':')[0]}; "
                                                    "read by the pipeline's own STL parser")
    for m in (texture.materials if texture is not None else []):
        for img in m.missing:
            st.report.setdefault("warnings", []).append(
                f"{p.name}: material {m.name!r} names the image {img!r}, which is not found (as written, with "
                "'\\' as '/', by its own name next to the MTL, in any case): the output's MTL names it, "
                "without a copy")
    if notes.get("stl_loops_dropped"):
        st.report.setdefault("warnings", []).append(f"{p.name}: {notes['stl_loops_dropped']} facet loops of fewer "
                                                    "than 3 vertices dropped")
    if notes.get("text_encoding"):
        st.report.setdefault("warnings", []).append(f"{p.name}: text in {notes['text_encoding']}")
    if notes.get("ply_header_lines_as_comments"):
        st.report.setdefault("warnings", []).append(
            f"{p.name}: its PLY header has lines that are not PLY keywords, read as comments: "
            + "; ".join(f"line {i}: {t!r}" for i, t in notes["ply_header_lines_as_comments"]))
    own = notes.get("off_reader") or notes.get("ply_reader")
    if own:
        why = own.split(";")[0]
        st.report.setdefault("warnings", []).append(
            f"{p.name}: {why}; read by the pipeline's own {'OFF' if notes.get('off_reader') else 'PLY'} parser"
            + (f", {notes['polygons_triangulated']} polygons split into triangles" if notes["polygons_triangulated"] else "")
            + (f", without its {', '.join(notes['dropped'])}" if notes["dropped"] else ""))
    elif notes.get("polygons_triangulated"):
        st.report.setdefault("warnings", []).append(
            f"{p.name}: {notes['polygons_triangulated']} polygons (faces of more than 3 corners) split into "
            "triangles; read as positions only" + (f", without its {', '.join(notes['dropped'])}" if notes["dropped"] else ""))
    return st
