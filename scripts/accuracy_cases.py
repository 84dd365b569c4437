#!/usr/bin/env python3
"""Ground-truth hole-filling cases (issue 4 item 1): cut holes and virtual scans.

    python scripts/accuracy_cases.py [--meshes NAME ...] [--radii R ...] [-k K] [--virtual NAME ...]
                                     [--views V] [--out DIR]

Two kinds of :class:`Case`, both with an exact ground truth:

``cut`` (:func:`cut_cases`)
    A geodesic disc removed from a real mesh: every face with a vertex closer than
    ``radius_rel`` × the bbox diagonal to the seed (Dijkstra distance along the edges,
    the removal rule of ``bench_optimizers.cut_geodesic_disc``) plus the kept islands
    it would enclose, when they are small (:data:`MAX_ISLAND_FRACTION` of its faces; a
    disc that goes round a limb and cuts off its end is rejected).  Meshes (:data:`MESHES`): the closed ``maxplanck_closed.obj``,
    ``screwdriver.ply``, ``kitten_genus1.off`` and, away from their own holes and
    borders, ``bunny_zipper.ply``, ``face_scan.off`` and ``demosthenes_bust.obj``.
    Radii 2 %, 5 % and 10 % of the diagonal, ``k`` seeds (default 3) per mesh and
    radius.

    Seeds, deterministic: start at the vertex farthest from the centroid, then
    farthest-point sampling on the Dijkstra distance.  A candidate is eligible when
    it is farther than ``radius + margin`` (``margin_rel`` × diagonal, default 2 %)
    from every existing boundary vertex and from the mesh's excluded region
    (:data:`MESHES`: maxplanck's synthetic planar neck cap, the lowest 10 % of its
    height along y -- the cap is only planar to a few degrees, so the generic
    planarity test below does not catch it).  The cut is REJECTED (and the next
    farthest eligible vertex tried, the rejection recorded in ``rejections``) when
    the removed patch is not a topological disc (one edge-connected component, Euler
    characteristic 1, one boundary loop, no pinched vertex), when the holed mesh does
    not have exactly one new boundary loop without a repeated vertex and without a
    pinched vertex, or when the patch is planar (all removed faces' normals within 1°
    of their mean).  Rejected seeds and their ``radius / 2`` neighbourhood are not
    tried again.

``virtual_scan`` (:func:`virtual_cases`)
    A multi-view virtual range scan of a closed mesh (``scripts/virtual_scan.py``,
    subset mode): the scan is the subset of the ground-truth faces seen by some view,
    its holes are all its boundary loops, the ground-truth patch is the unseen faces.

``fragments`` (:func:`fragment_cases`)
    A complete open mesh cut into 2 or 3 fragments by wavy strips 1-2 % of the diagonal
    wide (the blending operator's cases); the ground-truth patch is the removed strips.

Every case carries the holed mesh (``V_holed``, ``F_holed``, vertices in the order of
the complete mesh, compacted), its hole loops (in ``V_holed``'s numbering), the
removed patch as a mesh (``gt_V``, ``gt_F``), the complete mesh (``full_V``,
``full_F``), ``kept_vertex_ids`` (``V_holed[i] == full_V[kept_vertex_ids[i]]``
except for the scan noise) and the bbox diagonal of the complete mesh.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import bench_optimizers as bo  # noqa: E402  (SHARED, _edge_graph, _compact)

RADII = (0.02, 0.05, 0.10)
K_SEEDS = 3
MARGIN_REL = 0.02
PLANAR_DEG = 1.0
# kept islands that a cut encloses are removed with it up to this fraction of its faces;
# a cut that separates more (it goes round a limb) is rejected
MAX_ISLAND_FRACTION = 0.1

# short name -> file in ../shared/data and the region a seed's disc must stay away from
MESHES = {
    "maxplanck": {"file": "maxplanck_closed.obj", "exclude_low": (1, 0.10)},  # (axis, fraction of the height)
    "screwdriver": {"file": "screwdriver.ply"},
    "kitten": {"file": "kitten_genus1.off"},
    "bunny_zipper": {"file": "bunny_zipper.ply"},
    "face_scan": {"file": "face_scan.off"},
    "demosthenes": {"file": "demosthenes_bust.obj"},
}
# virtual scans: closed meshes only, so that every loop of the scan is a hole
VIRTUAL = ("maxplanck", "screwdriver", "kitten")


@dataclass
class Case:
    name: str
    mesh: str
    radius_rel: float | None
    V_holed: np.ndarray
    F_holed: np.ndarray
    holes: list                 # hole loops, (L,) arrays in V_holed's numbering
    gt_V: np.ndarray            # the removed patch(es) as a mesh
    gt_F: np.ndarray
    diag: float                 # bbox diagonal of the complete mesh
    kind: str = "cut"           # "cut" | "virtual_scan"
    full_V: np.ndarray | None = None   # the complete ground-truth mesh
    full_F: np.ndarray | None = None
    kept_vertex_ids: np.ndarray | None = None
    seed_vertex: int | None = None
    info: dict = field(default_factory=dict)

    def summary(self) -> dict:
        return {**{k: v for k, v in self.info.items() if np.isscalar(v)}, "name": self.name, "mesh": self.mesh, "kind": self.kind, "radius_rel": self.radius_rel,
                "seed_vertex": self.seed_vertex, "vertices": int(self.V_holed.shape[0]),
                "faces": int(self.F_holed.shape[0]), "holes": len(self.holes),
                "hole_edges": [int(h.size) for h in self.holes], "gt_faces": int(self.gt_F.shape[0]),
                "diag": self.diag}


# ---------------------------------------------------------------------------- loading
_MESH_CACHE: dict = {}


# what the pipeline's cleanup stage changed in a mesh given by path that was not an
# oriented edge-manifold as read (mesh label -> the stage's counts), for the reports
CLEANED: dict = {}


def _cleanup(V, F, p):
    """``(V, F)`` after the pipeline's own cleanup stage (``stages.cleanup``, default
    config: duplicates, degenerate faces, non-manifold edges, orientation), and its
    counts: what DDE itself would do to the scan before filling it."""
    from stages import cleanup
    from stages.api import compose_config
    from stages.state import MeshState

    st = MeshState(path=Path(p), V=V, F=F)
    st = cleanup.run(st, compose_config(["input=" + str(p)]).cleanup)
    V2, F2, _ = bo._compact(np.asarray(st.V, np.float64), np.asarray(st.F, np.int64))
    return V2, F2, dict(st.report.get("cleanup", {}))


def _split_pinched(V, F):
    """``(V, F, count)`` with every fan of a pinched vertex on its own vertex
    (:func:`dde.topology.split_pinched_vertices`): the peers' half-edge structures
    (CGAL's ``Polyhedron_3``, MeshLib) refuse a vertex with two fans."""
    from dde.topology import split_pinched_vertices

    F2, origin = split_pinched_vertices(F, V.shape[0])
    return V[origin], F2, int(np.unique(origin[V.shape[0]:]).size)


def load_mesh(name: str):
    """``(V, F)`` of a mesh of :data:`MESHES` (or a path), unreferenced vertices dropped;
    must be edge-manifold and oriented (the shared ones are, see MANIFEST.md).  A mesh
    given by path that is not (a raw scan: pymeshfix's StanfordBunny has 132
    non-manifold edges) is first put through the pipeline's cleanup stage, recorded in
    :data:`CLEANED`, and its pinched vertices are split (one vertex per fan);
    :class:`ValueError` names the file when it still is not."""
    from dde.topology import edge_face_counts
    from stages.io import read_mesh

    if name in _MESH_CACHE:
        return _MESH_CACHE[name]
    p = bo.SHARED / MESHES[name]["file"] if name in MESHES else bo.resolve_mesh_path(name)
    V, F, _, _ = read_mesh(p)
    welded = 0
    if name not in MESHES:  # coincident border vertices welded (a binary STL reads as a soup)
        from stages.cleanup import weld_duplicates
        V, F, welded = weld_duplicates(V, F)
    V, F, _ = bo._compact(V, F)
    ec = edge_face_counts(F)
    if name not in MESHES:
        before = ec
        if welded:
            CLEANED.setdefault(mesh_label(name), {"before": before, "cleanup": {}})["welded_vertices"] = welded
        if ec["non_manifold_edges"] or ec["misoriented_edges"]:
            V, F, counts = _cleanup(V, F, p)
            CLEANED.setdefault(mesh_label(name), {"before": before})["cleanup"] = counts
            ec = edge_face_counts(F)
        if not (ec["non_manifold_edges"] or ec["misoriented_edges"]):
            V, F, pinched = _split_pinched(V, F)
            if pinched:
                CLEANED.setdefault(mesh_label(name), {"before": before, "cleanup": {}})["pinched_split"] = pinched
    if ec["non_manifold_edges"] or ec["misoriented_edges"]:
        raise ValueError(f"{p}: not an oriented edge-manifold mesh ({ec})")
    _MESH_CACHE[name] = (V, F)
    return V, F


def mesh_label(name: str) -> str:
    """The name cases and table rows carry: a :data:`MESHES` key as is, a path by its
    file stem (``/data/bone.ply`` -> ``bone``)."""
    return name if name in MESHES else Path(name.split(":")[-1]).stem


# ---------------------------------------------------------------------------- cutting
def _unit_normals(V, F):
    q = V[F]
    n = np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def _loop_key(v) -> tuple:
    return tuple(np.sort(np.asarray(v)))


@dataclass
class MeshFacts:
    """What every cut of one mesh is checked against, computed once per mesh: its
    boundary loops (as :func:`_loop_key` keys), the face-component label of every face,
    and its own count of pinched vertices."""

    loops: set
    face_piece: np.ndarray
    pinched: int


def mesh_facts(V, F) -> MeshFacts:
    from dde.topology import boundary_loops, count_pinched_vertices, face_components

    n = V.shape[0]
    return MeshFacts(loops={_loop_key(L.vertices) for L in boundary_loops(F, n)},
                     face_piece=face_components(F, n)[1], pinched=count_pinched_vertices(F, n))


# a cut whose removed faces cover more than this many times the disc's area pi r^2 is rejected:
# the mesh is too coarse for the radius (on CGAL's 12-face cube a "2 %" disc removes 16-800x
# its area); over the cut cases of the shared meshes and of pymeshlab's samples it is 0.33-3.02
MAX_AREA_RATIO = 8.0


def cut_disc(V, F, seed: int, radius: float, *, G=None, facts: MeshFacts | None = None, max_grow: int = 3):
    """Cut the geodesic disc of ``radius`` (mesh units) around vertex ``seed``.

    Same removal rule as ``bench_optimizers.cut_geodesic_disc`` (which cannot be used
    here: it needs an existing boundary to pick its seed, and it returns no removed
    faces).  On a coarse mesh the disc's outline can touch itself at a vertex (the hole
    loop would repeat it); the faces around such vertices are then removed too, up to
    ``max_grow`` times, so the hole stays one simple loop and the removed patch, the
    ground truth, stays exactly what was cut.  Returns ``(removed_mask, V2, F2, loop,
    kept_ids)`` or raises :class:`ValueError` with the reason of the rejection:
    ``too coarse for this radius`` (:data:`MAX_AREA_RATIO`), ``patch not a disc: ...``,
    ``loops: ...``, ``pinched``, ``planar``.  ``facts``: the
    mesh's :func:`mesh_facts`, when the caller cuts it many times.
    """
    from scipy.sparse.csgraph import dijkstra

    from dde.geometry import face_areas

    G = bo._edge_graph(V, F) if G is None else G
    d = dijkstra(G, indices=seed, limit=1.5 * radius)
    removed = (d < radius)[F].any(axis=1)
    facts = mesh_facts(V, F) if facts is None else facts
    for grow in range(max_grow + 1):  # a few rounds at most
        ratio = float(face_areas(V, F[removed]).sum()) / (np.pi * radius ** 2)
        if ratio > MAX_AREA_RATIO:
            raise ValueError(f"too coarse for this radius: the faces touching the disc cover {ratio:.1f}x its "
                             f"area (more than MAX_AREA_RATIO={MAX_AREA_RATIO:g}), so the hole is not the disc")
        try:
            return _check_cut(V, F, removed, facts)
        except _Pinched as exc:
            if grow == max_grow:
                raise ValueError(str(exc)) from None
            removed = removed | np.isin(F, exc.vertices).any(axis=1)


class _Pinched(ValueError):
    """The cut's outline touches itself at ``vertices`` (ids of ``V``)."""

    def __init__(self, message: str, vertices: np.ndarray):
        super().__init__(message)
        self.vertices = vertices


def _check_cut(V, F, removed, facts: MeshFacts):
    """The checks of :func:`cut_disc` on one removed-face mask (kept islands enclosed
    by it are removed too)."""
    from dde.topology import boundary_loops, count_pinched_vertices, face_components, unique_edges

    n = V.shape[0]
    keep = ~removed
    # kept islands enclosed by the cut are removed too; the scan's other pieces are not
    lab0 = facts.face_piece
    piece = lab0 == np.bincount(lab0[removed]).argmax()
    nck, labk = face_components(F[keep & piece], n)
    if nck > 1:
        idx = np.nonzero(keep & piece)[0]
        island = labk != np.argmax(np.bincount(labk))
        if island.sum() > MAX_ISLAND_FRACTION * removed.sum():
            # the disc goes round a thin part (a limb, a tail): what it cuts off would be
            # ground truth that no filler can recover from the hole's outline
            raise ValueError(f"cut off: the disc separates {int(island.sum())} faces from the mesh "
                             f"(more than {MAX_ISLAND_FRACTION:g} x its own {int(removed.sum())})")
        keep[idx[island]] = False
    removed = ~keep
    # the patch: one component, chi = 1, one boundary loop, no pinched vertex
    P = F[removed]
    ncp, _ = face_components(P, n)
    pv = np.unique(P)
    chi = pv.size - unique_edges(P)[0].shape[0] + P.shape[0]
    if ncp != 1 or chi != 1:
        raise ValueError(f"patch not a disc: {ncp} components, chi {chi}")
    ploops = boundary_loops(P, n)
    if len(ploops) != 1:
        raise ValueError(f"patch not a disc: {len(ploops)} boundary loops")
    pl = ploops[0].vertices
    if np.unique(pl).size != pl.size or count_pinched_vertices(P, n):
        u, c = np.unique(pl, return_counts=True)
        raise _Pinched("pinched: the patch outline repeats a vertex", u[c > 1])
    N = _unit_normals(V, P)
    m = N.mean(0)
    m /= np.linalg.norm(m)
    if np.all(N @ m >= np.cos(np.radians(PLANAR_DEG))):
        raise ValueError("planar")
    V2, F2, kept = bo._compact(V, F[keep])
    before = facts.loops
    loops = boundary_loops(F2, V2.shape[0])
    new = [L for L in loops if _loop_key(kept[L.vertices]) not in before]
    if len(new) != 1 or len(loops) != len(before) + 1:
        raise ValueError(f"loops: the cut made {len(new)} new loops ({len(loops)} in all)")
    loop = new[0].vertices
    p2 = count_pinched_vertices(F2, V2.shape[0])
    pinched_new = p2 > facts.pinched  # the scan's own pinches stay
    if np.unique(loop).size != loop.size or pinched_new:
        u, c = np.unique(loop, return_counts=True)
        raise _Pinched("pinched: the hole loop repeats a vertex", kept[u[c > 1]])
    if _loop_key(kept[loop]) != _loop_key(pl):
        raise ValueError("loops: the patch boundary is not the hole loop")
    return removed, V2, F2, loop, kept


def _excluded_vertices(name: str, V, F) -> np.ndarray:
    """Vertices a disc must stay away from: the boundary and the mesh's excluded region."""
    from dde.topology import boundary_loops

    ex = np.zeros(V.shape[0], dtype=bool)
    for L in boundary_loops(F, V.shape[0]):
        ex[L.vertices] = True
    spec = MESHES.get(name, {}).get("exclude_low")
    if spec is not None:
        ax, frac = spec
        lo, hi = V[:, ax].min(), V[:, ax].max()
        ex |= V[:, ax] < lo + frac * (hi - lo)
    return ex


def cut_cases(name: str, radii=RADII, k: int = K_SEEDS, *, margin_rel: float = MARGIN_REL,
              max_tries: int | None = None, mesh=None) -> tuple[list[Case], list[dict]]:
    """``k`` cut cases per radius of mesh ``name`` (or of the arrays ``mesh=(V, F)``, an
    oriented edge-manifold mesh, named ``name``); returns ``(cases, rejections)``."""
    from scipy.sparse.csgraph import dijkstra

    V, F = load_mesh(name) if mesh is None else (np.asarray(mesh[0], np.float64), np.asarray(mesh[1], np.int64))
    label = mesh_label(name)
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    G = bo._edge_graph(V, F)
    ex = _excluded_vertices(name, V, F)
    d_ex = dijkstra(G, indices=np.nonzero(ex)[0], min_only=True) if ex.any() else np.full(V.shape[0], np.inf)
    facts = mesh_facts(V, F)
    # seeds in the largest connected piece (a scan's stray specks have no room for a disc)
    from scipy.sparse.csgraph import connected_components
    _, comp = connected_components(G, directed=False)
    main = comp == np.argmax(np.bincount(comp))
    start = int(np.argmax(np.where(main, np.linalg.norm(V - V[main].mean(0), axis=1), -np.inf)))
    d_start = dijkstra(G, indices=start)
    cases, rejections = [], []
    for r_rel in radii:
        r = r_rel * diag
        eligible = d_ex > r + margin_rel * diag
        eligible &= np.isfinite(d_start)  # the start vertex's component
        dmin = d_start.copy()
        if eligible[start]:
            dmin[start] = np.inf  # the start vertex itself is the first seed
        got, tries = 0, 0
        limit = max_tries or 10 * k
        while got < k and tries < limit and eligible.any():  # one iteration per tried seed
            tries += 1
            seed = int(np.argmax(np.where(eligible, dmin, -np.inf)))
            try:
                removed, V2, F2, loop, kept = cut_disc(V, F, seed, r, G=G, facts=facts)
            except ValueError as exc:
                rejections.append({"mesh": label, "radius_rel": r_rel, "seed_vertex": seed, "reason": str(exc)})
                near = dijkstra(G, indices=seed, limit=0.5 * r)
                eligible &= ~np.isfinite(near)
                continue
            P = F[removed]
            gV, gF, _ = bo._compact(V, P)
            cases.append(Case(name=f"{label}_r{round(100 * r_rel):02d}_s{got}", mesh=label, radius_rel=r_rel,
                              V_holed=V2, F_holed=F2, holes=[loop], gt_V=gV, gt_F=gF, diag=diag, kind="cut",
                              full_V=V, full_F=F, kept_vertex_ids=kept, seed_vertex=seed,
                              info={"removed_faces": int(removed.sum()), "hole_edges": int(loop.size),
                                    "tries": tries}))
            got += 1
            ds = dijkstra(G, indices=seed)
            dmin = np.minimum(np.where(np.isinf(dmin), d_start, dmin), ds)
            eligible[seed] = False
        if got < k:
            rejections.append({"mesh": label, "radius_rel": r_rel, "seed_vertex": None,
                               "reason": f"only {got} of {k} seeds found in {tries} tries"})
    return cases, rejections


# ---------------------------------------------------------------------------- virtual scans
def virtual_cases(names=VIRTUAL, views: int = 3, *, noise_rel: float = 0.0, **scan_kw) -> list[Case]:
    """One subset-mode virtual-scan case per mesh (see ``scripts/virtual_scan.py``)."""
    import virtual_scan as vs

    out = []
    for name in names:  # one scan per mesh
        V, F = load_mesh(name)
        s = vs.virtual_scan(V, F, views, noise_rel=noise_rel, **scan_kw)
        diag = float(np.linalg.norm(V.max(0) - V.min(0)))
        tag = f"_n{noise_rel:g}" if noise_rel else ""
        out.append(Case(name=f"{mesh_label(name)}_scan{views}{tag}", mesh=mesh_label(name), radius_rel=None, V_holed=s.V, F_holed=s.F,
                        holes=s.holes, gt_V=s.gt_V, gt_F=s.gt_F, diag=diag, kind="virtual_scan", full_V=V,
                        full_F=F, kept_vertex_ids=s.kept_vertex_ids,
                        info={k: v for k, v in s.info.items() if k != "cleanup"} | s.info["cleanup"]))
    return out


# ---------------------------------------------------------------------------- API
LAST_REJECTIONS: list = []
SKIPPED_MESHES: dict = {}  # label -> why the mesh gave no case (make_cases)


# ---------------------------------------------------------------------------- fragments
FRAGMENT_REJECTIONS: list = []  # fragment cuts that gave no fragment case (fragment_cases)
FRAGMENT_MESHES = ("face_scan",)
FRAGMENT_GAPS = (0.01, 0.02)


def cut_strips(V, F, gap_rel: float, pieces: int = 2):
    """Cut a mesh into fragments along wavy strips ``gap_rel`` of the diagonal wide (the
    faces whose centroid lies in a strip are removed): one strip across the longest
    extent (2 pieces), and with ``pieces=3`` a second one across one of the halves.
    Returns ``(removed_mask, V2, F2, kept_ids)``."""
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    c = V[F].mean(1)
    lo, ext = V.min(0), V.max(0) - V.min(0)
    a, b = np.argsort(ext)[2], np.argsort(ext)[1]
    t = (c[:, a] - lo[a]) / ext[a]
    s = (c[:, b] - lo[b]) / ext[b]
    strip = np.abs(s - (0.5 + 0.08 * np.sin(2 * np.pi * t))) < gap_rel * diag / ext[b] / 2
    if pieces == 3:
        strip |= (np.abs(t - (0.5 + 0.05 * np.sin(2 * np.pi * s))) < gap_rel * diag / ext[a] / 2) & (s > 0.5)
    V2, F2, kept = bo._compact(V, F[~strip])
    return strip, V2, F2, kept


def fragment_cases(names=FRAGMENT_MESHES, gaps=FRAGMENT_GAPS, pieces=(2, 3)) -> list[Case]:
    """Blending cases: complete meshes cut into 2 or 3 fragments by strips ``gaps`` of the
    diagonal wide (:func:`cut_strips`); the removed strips are the ground truth.
    ``holes`` is empty (the fragments have no hole of the cut: the gaps are open).  A cut
    that leaves the mesh in one piece (the strips missed a thin part, or they run along a
    closed mesh's handle) is no fragment case: it is recorded in
    :data:`FRAGMENT_REJECTIONS` instead."""
    from dde.topology import face_components

    out = []
    for name in names:  # a few meshes
        V, F = load_mesh(name)
        diag = float(np.linalg.norm(V.max(0) - V.min(0)))
        for g in gaps:
            for k in pieces:
                removed, V2, F2, kept = cut_strips(V, F, g, k)
                gV, gF, _ = bo._compact(V, F[removed])
                nfrag = face_components(F2, V2.shape[0])[0]
                if nfrag < 2:
                    FRAGMENT_REJECTIONS.append(f"{mesh_label(name)}_frag{k}_g{g:g}: the strips leave the mesh in "
                                               "one piece, so there is nothing to blend")
                    continue
                out.append(Case(name=f"{mesh_label(name)}_frag{k}_g{g:g}", mesh=mesh_label(name), radius_rel=g, V_holed=V2, F_holed=F2,
                                holes=[], gt_V=gV, gt_F=gF, diag=diag, kind="fragments", full_V=V, full_F=F,
                                kept_vertex_ids=kept, info={"fragments": int(nfrag), "gap_rel_diag": g}))
    return out


def make_cases(names=None, radii=RADII, k: int = K_SEEDS, *, virtual=None, views: int = 3,
               noise_rel: float = 0.0) -> list[Case]:
    """Cut cases of the meshes ``names`` (default all of :data:`MESHES`), ``k`` per radius,
    then virtual-scan cases of ``virtual`` (default :data:`VIRTUAL` when ``names`` is
    None, none otherwise).  A name ``"scan:<mesh>"`` in ``names`` asks for a virtual
    scan of that mesh.  The rejections are in :data:`LAST_REJECTIONS`."""
    if names is None:
        names = list(MESHES)
        virtual = VIRTUAL if virtual is None else virtual
    names = list(names)
    virtual = list(virtual or []) + [n.split(":", 1)[1] for n in names if n.startswith("scan:")]
    names = [n for n in names if not n.startswith("scan:")]
    from dde.errors import InputError

    cases, rej = [], []
    SKIPPED_MESHES.clear()
    for n in names:  # one mesh at a time
        try:
            c, r = cut_cases(n, radii, k)
        except (InputError, ValueError) as exc:  # an unreadable file, or not a surface: the others still run
            SKIPPED_MESHES[mesh_label(n)] = str(exc)
            print(f"skipped: {exc}", file=sys.stderr, flush=True)
            continue
        cases += c
        rej += r
        if not c:  # every seed rejected: said in the report, not only among the rejections
            why = sorted({x["reason"] for x in r if x.get("seed_vertex") is not None}) or [x["reason"] for x in r]
            SKIPPED_MESHES[mesh_label(n)] = "every cut was rejected (" + "; ".join(why)[:300] + ")"
    for n in virtual:  # one mesh at a time
        try:
            cases += virtual_cases([n], views, noise_rel=noise_rel)
        except (InputError, ValueError) as exc:
            SKIPPED_MESHES[f"scan:{mesh_label(n)}"] = str(exc)
            print(f"skipped its virtual scan: {exc}", file=sys.stderr, flush=True)
    LAST_REJECTIONS[:] = rej
    return cases


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="meshes: " + ", ".join(MESHES) + "; see the module docstring")
    ap.add_argument("--meshes", nargs="*", default=None, help="cut-case meshes (default: all)")
    ap.add_argument("--radii", type=float, nargs="*", default=list(RADII), help="fractions of the diagonal")
    ap.add_argument("-k", type=int, default=K_SEEDS, help="seeds per mesh and radius")
    ap.add_argument("--virtual", nargs="*", default=None, help=f"virtual-scan meshes (default {list(VIRTUAL)})")
    ap.add_argument("--views", type=int, default=3)
    ap.add_argument("--noise", type=float, default=0.0, help="scan noise sigma, fraction of the diagonal")
    ap.add_argument("--out", type=Path, help="write every case's holed mesh and GT patch (PLY) and cases.json")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    names = list(MESHES) if a.meshes is None else a.meshes
    virtual = list(VIRTUAL) if a.virtual is None else a.virtual
    timing = {}
    cases = []
    rej = []
    for n in names:
        t = time.perf_counter()
        cases += make_cases([n], a.radii, a.k)
        rej += LAST_REJECTIONS
        timing[n] = time.perf_counter() - t
    for n in virtual:
        t = time.perf_counter()
        cases += virtual_cases([n], a.views, noise_rel=a.noise)
        timing[f"scan:{n}"] = time.perf_counter() - t
    for c in cases:
        s = c.summary()
        print(f"{s['name']:28s} {s['kind']:12s} holes {s['holes']:3d} edges {str(s['hole_edges'][:6]):28s} "
              f"gt faces {s['gt_faces']}")
    print(f"{len(cases)} cases, {len(rej)} rejections, {time.perf_counter() - t0:.1f} s")
    for r in rej:
        print("  rejected:", r)
    print("seconds per mesh:", {k: round(v, 2) for k, v in timing.items()})
    if a.out:
        from stages.io import write_mesh
        a.out.mkdir(parents=True, exist_ok=True)
        for c in cases:
            write_mesh(a.out / f"{c.name}.ply", c.V_holed, c.F_holed)
            write_mesh(a.out / f"{c.name}_gt.ply", c.gt_V, c.gt_F)
        (a.out / "cases.json").write_text(json.dumps({"cases": [c.summary() for c in cases], "rejections": rej,
                                                      "seconds": timing}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
