"""Stage *merge*: put the new vertices and faces of every chart back into the mesh.

Old vertices keep their index and their exact position; new vertices are appended
in the order of the fills.  Pinched-vertex copies of a chart map back to their one
global vertex.  The result is checked: edge-manifold, consistently oriented, and
every filled hole closed.
"""
from __future__ import annotations

import numpy as np

from dde.errors import TopologyError
from dde.geometry import vertex_normals
from dde.topology import edge_face_counts, misoriented_edges, twins, unique_edges
from .state import MeshState


def check_new_faces(n_vertices: int, F: np.ndarray, m0: int, what: str, path) -> np.ndarray:
    """The faces ``F[m0:]`` were added to ``F[:m0]``: raise :class:`TopologyError` (naming
    ``what`` produced it, and the file) when an edge near them is non-manifold or
    misoriented.  Only the faces at their vertices are checked (the rest did not change);
    returns their indices."""
    sub = _faces_at_new_vertices(n_vertices, F, m0)
    ec = edge_face_counts(F[sub])
    if ec["non_manifold_edges"] or ec["misoriented_edges"]:
        raise TopologyError(f"{what} produced {ec['non_manifold_edges']} non-manifold and "
                            f"{ec['misoriented_edges']} misoriented edges", str(path))
    return sub


def _faces_at_new_vertices(n_vertices: int, F: np.ndarray, m0: int) -> np.ndarray:
    """The indices of the faces of ``F`` that touch a vertex of a new face ``F[m0:]``:
    they hold every face of every edge of a new face, so edge counts there are exact."""
    touched = np.zeros(n_vertices, dtype=bool)
    touched[F[m0:].reshape(-1)] = True
    return np.nonzero(touched[F].any(axis=1))[0]


def _fills_on_bad_edges(n_vertices: int, F: np.ndarray, m0: int, owner: np.ndarray) -> tuple[set, np.ndarray]:
    """The fills to drop so that the faces ``F[m0:]`` (fill ``owner[t]`` made face
    ``m0 + t``) leave every edge near them manifold and consistently oriented: on each edge
    with three or more faces, or two in the same direction, the fill of its new faces if
    one fill made them, else every fill there but the first (the earlier fills stay).
    Also returns :func:`_faces_at_new_vertices`, the faces checked."""
    sub = _faces_at_new_vertices(n_vertices, F, m0)
    edges = unique_edges(F[sub])
    _, counts, he_edge = edges
    bad_edge = (counts > 2) | misoriented_edges(F[sub], edges)
    if not bad_edge.any():
        return set(), sub
    face = sub[np.arange(he_edge.size) // 3]  # the face of every half-edge of the subset
    drop: set = set()
    for e in np.nonzero(bad_edge)[0]:  # one iteration per bad edge: rare, a few
        fs = face[he_edge == e]
        own = sorted({int(owner[f - m0]) for f in fs if f >= m0})
        drop.update(own if len(own) == 1 else own[1:])
    return drop, sub


def new_face_texture(state: MeshState, chart, faces: np.ndarray, tex_new: np.ndarray | None,
                     rim_halfedges: np.ndarray, clamp: bool = False):
    """Per-corner texture coordinates ``(t, 3, 2)`` and materials ``(t,)`` of new faces
    (``faces`` in ``[chart vertices, new vertices]``) along a rim (a hole or border,
    given by its global half-edges ``3 * face + corner``, old faces on their left).

    A rim corner takes the coordinates of the old face across the rim edge that starts
    there (so a fill next to a texture seam takes that side's coordinates, not a mean of
    two charts); the other old corners their chart vertex's; new corners ``tex_new``
    (``(k, 2)``), clamped into ``[0, 1]²`` when ``clamp``.
    The material is that of the rim's faces (the most common).  ``how`` is
    ``"seamless"``, or ``"seam"`` when a rim vertex lies on a texture seam."""
    tex = state.texture
    tex_new = np.zeros((0, 2)) if tex_new is None else tex_new
    if clamp:
        tex_new = np.clip(tex_new, 0.0, 1.0)
    U = np.vstack([chart.tex_uv, tex_new])
    rf, rc = rim_halfedges // 3, rim_halfedges % 3
    rim_v = state.F[rf, rc]
    rim_uv = np.zeros((state.V.shape[0], 2))
    rim_uv[rim_v] = tex.uv[rf, rc]
    is_rim = np.zeros(state.V.shape[0], dtype=bool)
    is_rim[rim_v] = True
    n = chart.vertices.size
    old = np.arange(n)
    on = is_rim[chart.vertices[old]]
    U[old[on]] = rim_uv[chart.vertices[old[on]]]
    uv = U[faces]
    vals, cnt = np.unique(tex.material[rf], return_counts=True)
    mat = np.full(faces.shape[0], int(vals[np.argmax(cnt)]) if vals.size else -1, dtype=np.int64)
    how = "seam" if bool(np.any(chart.tex_seam[on])) else "seamless"
    return uv, mat, how


def run(state: MeshState, cfg) -> MeshState:
    n0, m0 = state.V.shape[0], state.F.shape[0]
    # a fill that would leave a non-manifold or misoriented edge is dropped, its hole left
    # open with the reason, instead of failing the mesh (the dde stage's guards should
    # have refused it: this is the last line of defence)
    # (F: the merged faces, new ones in the order of the fills; sub: the faces checked there)
    F, sub = None, None
    while state.fills:  # one iteration per round of dropped fills (usually none)
        base, Fs, own = n0, [state.F], []
        for i, (chart, hid, fill) in enumerate(state.fills):  # one iteration per filled hole
            Fs.append(np.concatenate([chart.vertices, base + np.arange(fill.points.shape[0])])[fill.faces])
            own.append(np.full(fill.faces.shape[0], i))
            base += fill.points.shape[0]
        F = np.vstack(Fs).astype(np.int64)
        drop, sub = _fills_on_bad_edges(base, F, m0, np.concatenate(own))
        if not drop:
            break
        for i in drop:
            hid = state.fills[i][1]
            state.loops[hid].reason = (f"its fill ({state.fills[i][2].parameterization}) would make an edge "
                                       f"that is not manifold or not consistently oriented: dropped at merge")
        state.fills = [f for i, f in enumerate(state.fills) if i not in drop]
    if not state.fills:
        F = np.asarray(state.F, dtype=np.int64)
    Vs, Cs = [state.V], []
    mbase = m0
    groups = []
    for chart, hid, fill in state.fills:  # one iteration per filled hole
        groups.append(mbase + np.arange(fill.faces.shape[0]))
        mbase += fill.faces.shape[0]
        Vs.append(fill.points)
        if state.colors is not None:
            Cs.append(np.clip(fill.attributes[:, :3], 0.0, 1.0) if fill.attributes is not None
                      else np.full((fill.points.shape[0], 3), 0.5))
    V = np.vstack(Vs)
    if state.texture is not None and state.fills:
        uvs, mats = [], []
        for chart, hid, fill in state.fills:  # one iteration per filled hole
            uv, mat, how = new_face_texture(state, chart, fill.faces, fill.attributes[:, -2:],
                                            state.loops[hid].halfedges)
            uvs.append(uv)
            mats.append(mat)
            state.loops[hid].texture = how
        state.texture = state.texture.append(np.concatenate(uvs), np.concatenate(mats))
    if state.colors is not None:
        state.colors = np.vstack([state.colors] + Cs)
    if state.normals is not None:
        Nv = vertex_normals(V, F)
        N = Nv.copy()
        N[:n0] = state.normals
        # the normals of the filled holes' rims change with their new fans
        rim = np.unique(np.concatenate([state.loops[h].vertices for _, h, _ in state.fills])) \
            if state.fills else np.zeros(0, np.int64)
        N[rim] = Nv[rim]
        state.normals = N
    # Checks, local to the fills (sub, from the loop above: every edge of a new face is
    # manifold and consistently oriented there; edges elsewhere did not change, the input
    # was checked by the cleanup stage): every filled hole is closed.
    before = state.new_faces if state.new_faces is not None and state.new_faces.size == m0 else \
        np.zeros(m0, dtype=bool)  # faces that an earlier stage (blend) added stay new
    if not state.fills:
        state.n_old_vertices, state.V, state.F = n0, V, F
        state.new_faces = before.copy()
        return state
    tw = twins(F[sub], V.shape[0])
    pos = np.full(F.shape[0], -1, dtype=np.int64)
    pos[sub] = np.arange(sub.size)
    for _, hid, _ in state.fills:  # one iteration per filled hole
        L = state.loops[hid]
        h = 3 * pos[L.halfedges // 3] + L.halfedges % 3  # the hole's half-edges in the subset
        if np.any(pos[L.halfedges // 3] < 0) or np.any(tw[h] < 0):
            raise TopologyError(f"hole {hid} is not closed after the merge", str(state.path))
        L.filled = True
    state.n_old_vertices, state.V, state.F = n0, V, F
    state.new_faces = np.r_[before, np.ones(F.shape[0] - m0, dtype=bool)]
    state.new_face_groups = list(state.new_face_groups or []) + groups
    return state
