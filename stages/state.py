"""The state that flows through the stages."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class Loop:
    """A boundary loop of the cleaned mesh and what the pipeline decided for it."""

    id: int
    vertices: np.ndarray      # (L,) global vertex ids, faces on the left
    halfedges: np.ndarray     # (L,) global half-edge ids (3*face + corner)
    component: int            # edge-connected component of its faces
    perimeter: float          # 3D length, in mesh units
    kind: str = "hole"        # "hole" (to fill) or "border" (left open)
    reason: str = ""          # why it is a border, or why it was not filled
    chart: int | None = None  # chart that filled it
    filled: bool = False
    texture: str | None = None  # how its new faces were textured: "seamless" or "seam"
    unchartable: bool = False  # no per-hole ring around it, at any width tried, is a disc with holes

    @property
    def edges(self) -> int:
        return int(self.vertices.size)


@dataclass
class Chart:
    """A topological disc (possibly with holes) cut out of the mesh for DDE.

    ``vertices[i]`` is the global vertex of local vertex ``i`` (a pinched global vertex
    may appear several times, once per fan); ``F`` is in local ids.
    """

    id: int
    strategy: str             # "global" or "per_hole"
    faces: np.ndarray         # (m_c,) global face ids
    vertices: np.ndarray      # (n_c,) global vertex of each local vertex
    F: np.ndarray             # (m_c, 3) local faces
    holes: list               # loop ids filled in this chart
    hole_loops: list          # local vertex loops, same order as ``holes``
    ring_width: int | None = None
    loops: list | None = None  # every BoundaryLoop of the chart (local ids, longest first)
    UV: np.ndarray | None = None
    tex_uv: np.ndarray | None = None    # (n_c, 2) texture coordinates per chart vertex (mean of its corners)
    tex_seam: np.ndarray | None = None  # (n_c,) bool: the vertex's corners disagree (a texture seam)


@dataclass
class MeshState:
    """A mesh plus everything the stages learned about it."""

    path: Path
    V: np.ndarray                          # (n, 3) float64
    F: np.ndarray                          # (m, 3) int64
    colors: np.ndarray | None = None       # (n, 3) float64 in [0, 1]
    normals: np.ndarray | None = None      # (n, 3) float64
    texture: object | None = None          # stages.texture.Texture: per-corner UVs aligned with F
    clean_V: np.ndarray | None = None      # the mesh after cleanup (what the metrics compare with)
    clean_F: np.ndarray | None = None
    input_vertex_map: np.ndarray | None = None  # (n_input,) input vertex -> current vertex (-1: removed), set by cleanup
    loops: list = field(default_factory=list)
    charts: list = field(default_factory=list)
    fills: list = field(default_factory=list)  # (chart, HoleFill) pairs, set by the dde stage
    n_old_vertices: int | None = None      # vertices before the merge (old ones keep their ids)
    new_faces: np.ndarray | None = None    # (m,) bool, after merge: face is new
    new_face_groups: list = field(default_factory=list)  # face ids of each fill / extension, in order
    extensions: list = field(default_factory=list)  # (loop id, Chart, BorderExtension), set by extrapolate
    blends: list = field(default_factory=list)  # dde.blend.BlendResult of every blend, set by the blend stage
    face_component: np.ndarray | None = None  # (m,) int, set by the charts stage
    moved_faces: np.ndarray | None = None  # (m,) bool, set by the smooth stage: faces with a vertex it moved
    outputs: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict)

    _vertex_faces: tuple | None = field(default=None, repr=False, compare=False)

    def vertex_faces(self):
        """The ``(n, m)`` vertex-face incidence (:func:`dde.topology.vertex_face_incidence`)
        of the current ``(V, F)``, built once per ``F`` array and shared by the stages that
        take face rings (holes, charts, the dde stage's retries).  Rebuilt when ``F`` is
        replaced (every stage that changes the faces assigns a new array)."""
        from dde.topology import vertex_face_incidence

        c = self._vertex_faces
        if c is None or c[0] is not self.F or c[1] != (self.V.shape[0], self.F.shape[0]):
            c = (self.F, (self.V.shape[0], self.F.shape[0]), vertex_face_incidence(self.F, self.V.shape[0]))
            self._vertex_faces = c
        return c[2]

    @property
    def diag(self) -> float:
        """Length of the bounding-box diagonal, in mesh units."""
        if self.V.shape[0] == 0:
            return 0.0
        return float(np.linalg.norm(self.V.max(0) - self.V.min(0)))

    @property
    def mean_edge_length(self) -> float:
        if self.F.shape[0] == 0:
            return 0.0
        q = self.V[self.F]
        return float(np.mean(np.linalg.norm(q - q[:, [1, 2, 0]], axis=2)))
