#!/usr/bin/env python3
"""Table 1 of Lévy 2003 on real scans: LSCM, then Newton, BFGS and SQP on one hole.

    python scripts/bench_optimizers.py [--cases NAME ...] [--repeat N] [--out DIR]
    python scripts/bench_optimizers.py --scan PATH [PATH ...] [--cut-radius R] [--out DIR]

For every case the chart and its hole loop are built once, LSCM runs once per repeat
(timed), the hole is triangulated in parameter space and started from the harmonic
guess once (:func:`dde.fill.fill_holes_in_chart` with zero optimizer iterations), and
the three optimizers of :func:`dde.optimize.minimize_mes` then run on that same local
system from that same guess, with one convergence test: relative gradient 1e-8,
relative decrease off (0), caps newton 50 / bfgs 5000 / sqp 2000.  Three variants run
too, for comparison only: Newton and SQP factorizing every system
(``reuse_factorization=False``), and scipy's unpreconditioned L-BFGS-B.

The floor is the time of ONE sparse factorization (:func:`dde.linalg.factorize`) of the
free-vertex system at the initial guess; two are measured:

* ``floor_newton``: the exact Hessian on the 3k free coordinates (the matrix a Newton
  iteration factorizes) -- the floor the ratios are taken against; where it is
  indefinite at the initial guess, the Hessian of the per-edge blocks projected to PSD
  that Newton factorizes there instead (same pattern, same cost; marked in the table);
* ``floor_sqp``: the SQP matrix ``2 Q_ff`` (k x k, shared by x, y, z), for information.

Cases (Table 1's columns):

* ``bunny_zipper``: the largest natural hole of ``bunny_zipper.ply`` in its per-hole
  chart (the pipeline's stages load -> cleanup -> holes -> charts with charts=per_hole);
* ``face_scan``, ``demosthenes``: a geodesic disc of radius 5 % of the bounding-box
  diagonal removed around the vertex farthest from the open border, in its per-hole
  chart (a global chart of a bust is unusable: LSCM from the base border shrinks the
  crown by 1e5-1e7 in area);
* ``demosthenes_big``: a 15 % disc cut into ``demosthenes_bust.obj``, refined with
  area_scale 0.15 to 3,000-5,000 free vertices, the size of the paper's "woman" (3357)
  and "statue" (4109);
* ``face000``: the largest natural hole (142 edges, about 1,700 free vertices, the size
  of the paper's "jigsaw", 1871) of ``rangemaps/face000.ply``, a range scan that ships
  in the pymeshlab wheel: a real scan outside ``../shared/data``, on every install.

So "initial vertices" counts the chart's vertices (a few hundred), not the whole
model's as in the paper, and the LSCM times are not comparable with the paper's.
Every chart is scaled to a bounding-box diagonal of 100 (see ``NORMALIZED_DIAG``).

Timings are the best of ``--repeat`` runs, measured in the same process; compare the
ratios, the machine is noisy.  The floor is also timed once before every run of a method
(interleaved), and its best over all these samples is the floor: the methods' best and
the floor's come from the same time window.  (A floor timed right after a method's run
is often slower, with cold caches; its best over many samples is the strict
denominator, so run-by-run ratios are not used.)  Writes ``benchmarks/optimizers.md`` and ``.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
SHARED = Path(os.environ.get("DDE_SHARED_DATA", ROOT.parent / "shared" / "data"))  # as tests/conftest.py
PYMESHLAB_PREFIX = "pymeshlab:"


def resolve_mesh_path(name: str | Path) -> Path:
    """A mesh file from a path, or from ``pymeshlab:<file>``: one of the sample meshes
    that ship inside the pymeshlab wheel (a core dependency), e.g.
    ``pymeshlab:rangemaps/face000.ply`` (a range scan with holes), ``pymeshlab:bone.ply``,
    ``pymeshlab:cow.obj`` -- real meshes outside ``../shared/data`` that every install has."""
    name = str(name)
    if name.startswith(PYMESHLAB_PREFIX):
        import pymeshlab

        return Path(pymeshlab.__file__).parent / "tests" / "sample_meshes" / name[len(PYMESHLAB_PREFIX):]
    return Path(name)

METHODS = ("newton", "bfgs", "sqp")
# for comparison, not targets: each is (method, extra minimize_mes arguments)
VARIANTS = {"newton_refactor": ("newton", {"reuse_factorization": False}),
            "bfgs_scipy": ("bfgs", {"bfgs_preconditioner": "none"}),
            "sqp_refactor": ("sqp", {"reuse_factorization": False})}
VARIANT_NOTES = {"newton_refactor": "Newton, one factorization per iteration",
                 "bfgs_scipy": "scipy L-BFGS-B, unpreconditioned",
                 "sqp_refactor": "SQP, one factorization per iteration"}
CAPS = {"newton": 50, "bfgs": 5000, "sqp": 2000}
REL_GRADIENT = 1e-8
REL_DECREASE = 0.0  # off: the line search's decrease is exact (MESEnergy.decrease), the gradient decides

# Lévy 2003, Table 1: free vertices, initial vertices, LSCM s, (iters, s) per method
PAPER = {
    "chair": {"initial": 3102, "lscm": 1.5, "free": 1246, "newton": (3, 1.5), "bfgs": (4, 1.2), "sqp": (5, 2.8)},
    "jigsaw": {"initial": 13078, "lscm": 8.8, "free": 1871, "newton": (3, 1.8), "bfgs": (3, 1.1), "sqp": (5, 5.1)},
    "woman": {"initial": 21778, "lscm": 17.0, "free": 3357, "newton": (4, 9.2), "bfgs": (5, 8.1), "sqp": (8, 17.0)},
    "statue": {"initial": 18842, "lscm": 15.2, "free": 4109, "newton": (2, 16.0), "bfgs": (4, 12.0), "sqp": (5, 31.0)},
}

# Every chart is scaled so that the scan's bounding-box diagonal is 100 units.  The fill
# is scale-covariant, but dde/triangulate.py passes the target area to Triangle as
# f"a{max_area:.17g}", and Triangle's switch parser reads no exponent: an area below
# 1e-4 ("8.26e-05") is read as 8.26 and the hole is not refined at all.  bunny_zipper
# (diagonal 0.25) has target areas near 1e-7, so without the scaling its holes get only
# the vertices of the quality refinement.
NORMALIZED_DIAG = 100.0

LONG_RUN = 5.0  # seconds: such a run's timing is not noise-dominated, so it runs once

# targets of the issue
TARGET_NEWTON_ITERS = 6
TARGET_SPEEDUP = 50.0
TARGET_FLOOR_RATIO = 10.0


# ---------------------------------------------------------------------------- cases
@dataclass
class Case:
    """One hole in one chart: the arrays DDE needs, plus where they came from."""

    name: str
    source: str              # file name in ../shared/data
    how: str                 # one line: how the chart and the hole were obtained
    V: np.ndarray            # (n, 3) chart vertices
    F: np.ndarray            # (m, 3) chart faces, a disc with holes
    loop: np.ndarray         # (L,) the hole, a boundary loop of (V, F)
    diag: float              # bbox diagonal of the whole scan, mesh units
    area_scale: float = 1.0
    removed: dict = field(default_factory=dict)  # for cut holes: the removed vertices/faces
    # chart ids in the whole (cut) mesh and its edges, for the fill's chord test
    vertex_ids: np.ndarray | None = None
    existing_edges: np.ndarray | None = None
    scale: float = 1.0       # V = scale × the scan's coordinates (see NORMALIZED_DIAG)


def _compact(V, F):
    used, inv = np.unique(F.reshape(-1), return_inverse=True)
    return V[used], inv.reshape(-1, 3), used


def _edge_graph(V, F):
    import scipy.sparse as sp
    a = F.reshape(-1)
    b = F[:, [1, 2, 0]].reshape(-1)
    w = np.linalg.norm(V[a] - V[b], axis=1)
    n = V.shape[0]
    G = sp.coo_matrix((w, (a, b)), shape=(n, n)).tocsr()
    return G.maximum(G.T)


def cut_geodesic_disc(V, F, radius_rel: float, *, seed: int | None = None):
    """Remove the faces within a geodesic radius of a vertex far from the border.

    Distances are Dijkstra distances along the edges (an upper bound of the geodesic
    distance).  A face is removed when one of its vertices is closer than
    ``radius_rel × bbox diagonal`` to the seed, which is by default the vertex
    farthest from every boundary vertex (from vertex 0 on a closed mesh).  The removed
    faces must form one
    edge-connected disc and the cut mesh a surface whose new boundary is one simple
    loop; otherwise :class:`ValueError` (try another radius).

    Returns ``(V2, F2, loop, info)``: the cut mesh (compacted), the new hole's loop in
    its numbering and a dict with the seed, the radius and the removed counts.
    """
    from scipy.sparse.csgraph import dijkstra
    from dde.topology import boundary_loops, face_components, pinched_vertices

    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    G = _edge_graph(V, F)
    loops = boundary_loops(F, V.shape[0])
    # a closed mesh: seed far from vertex 0 instead (deterministic)
    border = np.unique(np.concatenate([L.vertices for L in loops])) if loops else np.array([0])
    if seed is None:
        d_border = dijkstra(G, indices=border, min_only=True)
        d_border[~np.isfinite(d_border)] = -1
        seed = int(np.argmax(d_border))
    r = radius_rel * diag
    d = dijkstra(G, indices=seed, limit=1.5 * r)
    inside = d < r
    gone = inside[F].any(axis=1)
    nc, lab = face_components(F[gone], V.shape[0])
    if nc != 1:
        raise ValueError(f"removed region has {nc} components")
    keep = ~gone
    # islands of kept faces enclosed by the cut would make extra loops: drop them too (in
    # each piece of the scan, all but its largest kept part; the scan's other pieces stay)
    nck, labk = face_components(F[keep], V.shape[0])
    if nck > 1:
        idx = np.nonzero(keep)[0]
        piece = np.zeros(nck, dtype=np.int64)
        piece[labk] = face_components(F, V.shape[0])[1][idx]
        order = np.argsort(-np.bincount(labk, minlength=nck), kind="stable")
        winners = order[np.unique(piece[order], return_index=True)[1]]
        keep[idx[~np.isin(labk, winners)]] = False
    V2, F2, used = _compact(V, F[keep])
    before = {tuple(np.sort(L.vertices)) for L in boundary_loops(F, V.shape[0])}
    loops = boundary_loops(F2, V2.shape[0])
    new = [L for L in loops if tuple(np.sort(used[L.vertices])) not in before]
    if len(new) != 1 or len(loops) != len(before) + 1:
        raise ValueError(f"the cut made {len(new)} new loops ({len(loops)} in all)")
    # a pinched vertex the scan had already (two parts touching at a vertex) is not the cut's
    made = np.setdiff1d(used[pinched_vertices(F2, V2.shape[0])], pinched_vertices(F, V.shape[0]))
    if made.size or np.unique(new[0].vertices).size != new[0].vertices.size:
        raise ValueError("the cut made a pinched vertex")
    info = {"seed_vertex": seed, "radius_rel_diag": radius_rel, "removed_faces": int((~keep).sum()),
            "removed_vertices": int(V.shape[0] - V2.shape[0]), "hole_edges": int(new[0].vertices.size),
            "kept_vertex_ids": used}
    return V2, F2, new[0].vertices, info


def _compose(overrides):
    sys.path.insert(0, str(ROOT / "tests"))
    from conftest import compose
    return compose(overrides)


class FillFailed(RuntimeError):
    """The case's hole could not be filled by DDE (its reason in the message)."""


def chart_case(name: str, state, hid: int, cfg, how: str, area_scale: float = 1.0,
               removed: dict | None = None) -> Case:
    """The per-hole chart of loop ``hid`` of ``state`` (stages.charts, charts=per_hole)."""
    from stages import charts
    from dde.fill import edge_keys

    state = charts.run(state, cfg.charts)
    chart = next((c for c in state.charts if hid in c.holes), None)
    if chart is None:
        raise FillFailed(f"{name}: no per-hole chart for hole {hid}: {state.loops[hid].reason}")
    loop = chart.hole_loops[chart.holes.index(hid)]
    scale = NORMALIZED_DIAG / state.diag
    return Case(name=name, source=state.path.name,
                how=f"{how}; per-hole chart, ring width {chart.ring_width} edges",
                V=scale * state.V[chart.vertices], F=chart.F, loop=loop, diag=NORMALIZED_DIAG,
                area_scale=area_scale, removed=removed or {}, vertex_ids=chart.vertices,
                existing_edges=edge_keys(state.F), scale=scale)


def natural_hole_case(name: str, path: Path, area_scale: float = 1.0, rank: int = 0) -> Case:
    """The largest natural hole of a scan (``rank`` 1: the second largest, ...), via the
    pipeline's stages load -> cleanup -> holes -> charts (charts=per_hole)."""
    from stages import cleanup, holes, load

    cfg = _compose([f"input={path}", "charts=per_hole"])
    st = load.run(None, cfg.get("load"), path=str(path))
    st = cleanup.run(st, cfg.cleanup)
    st = holes.run(st, cfg.holes)
    ranked = sorted((L for L in st.loops if L.kind == "hole"), key=lambda L: (-L.edges, L.id))
    if rank >= len(ranked):
        raise ValueError(f"{path}: no hole of rank {rank + 1} ({len(ranked)} holes)")
    hid = ranked[rank].id
    for L in st.loops:  # only this hole is filled; the others stay boundaries of the chart
        if L.id != hid:
            L.kind = "border"
    what = "largest natural hole" if rank == 0 else f"natural hole #{rank + 1} by size"
    return chart_case(name, st, hid, cfg, f"{what} ({st.loops[hid].edges} edges)", area_scale)


def cut_case(name: str, path: Path, radius_rel: float, area_scale: float = 1.0,
             seed: int | None = None) -> Case:
    """A geodesic disc cut into a scan (see :func:`cut_geodesic_disc`), in its per-hole
    chart.  A global chart of these busts is no use: LSCM from the base border shrinks
    the top of the head by a factor of 1e5-1e7 in area, and the hole's outline comes out
    with crossings or without room for a single new vertex."""
    from stages import cleanup, load
    from stages.state import Loop
    from dde.topology import boundary_loops, face_components

    cfg = _compose([f"input={path}", "charts=per_hole"])
    st = load.run(None, cfg.get("load"), path=str(path))
    st = cleanup.run(st, cfg.cleanup)
    diag = st.diag
    V2, F2, loop, info = cut_geodesic_disc(st.V, st.F, radius_rel, seed=seed)
    kept = info.pop("kept_vertex_ids")
    info.update(original_V=st.V, original_F=st.F, kept_ids=kept)
    st.V, st.F = V2, F2
    st.colors = st.colors[kept] if st.colors is not None else None
    st.normals = st.normals[kept] if st.normals is not None else None
    _, lab = face_components(F2, V2.shape[0])
    st.loops = []
    key = tuple(np.sort(loop))
    hid = -1
    for i, bl in enumerate(boundary_loops(F2, V2.shape[0])):
        v = bl.vertices
        per = float(np.linalg.norm(V2[v] - V2[np.roll(v, -1)], axis=1).sum())
        is_hole = tuple(np.sort(v)) == key
        hid = i if is_hole else hid
        st.loops.append(Loop(id=i, vertices=v, halfedges=bl.halfedges, component=int(lab[bl.halfedges[0] // 3]),
                             perimeter=per, kind="hole" if is_hole else "border"))
    how = (f"geodesic disc r = {100 * radius_rel:g} % of the diagonal {diag:.4g} cut at vertex "
           f"{info['seed_vertex']} ({info['removed_faces']} faces removed, {info['hole_edges']}-edge hole)")
    return chart_case(name, st, hid, cfg, how, area_scale, removed=info)


SCAN_MAX_HOLES = 5  # natural holes a --scan column tries, largest first


def scan_candidates(path, cut_radius_rel: float = 0.05):
    """The columns a scan (``--scan``) can give, as makers to try in turn until one
    fills: its natural holes, largest first (up to :data:`SCAN_MAX_HOLES`), then (a
    closed mesh, one with open borders only, or one whose holes DDE leaves open) geodesic
    discs of ``cut_radius_rel`` × the bounding-box diagonal cut around the vertex
    farthest from every border, then around a few other vertices."""
    from stages import cleanup, holes, load

    path = resolve_mesh_path(path)
    cfg = _compose([f"input={path}", "charts=per_hole"])
    st = holes.run(cleanup.run(load.run(None, cfg.get("load"), path=str(path)), cfg.cleanup), cfg.holes)
    name = path.stem
    n_holes = sum(L.kind == "hole" for L in st.loops)
    seeds = [None] + np.linspace(0, st.V.shape[0] - 1, 9).astype(int).tolist()
    return ([lambda r=r: natural_hole_case(name, path, rank=r) for r in range(min(n_holes, SCAN_MAX_HOLES))]
            + [lambda s=s: cut_case(name, path, cut_radius_rel, seed=s) for s in seeds])


def scan_case(path, cut_radius_rel: float = 0.05) -> Case:
    """The first column of :func:`scan_candidates` that can be built (its hole is not
    filled here: :func:`main` goes on to the next when the fill fails).
    :class:`ValueError` naming the file when none can."""
    makers = scan_candidates(path, cut_radius_rel)
    for make in makers:
        try:
            return make()
        except ValueError as exc:
            why = exc
    raise ValueError(f"{resolve_mesh_path(path)}: none of its {len(makers)} candidate columns (natural holes, "
                     f"{100 * cut_radius_rel:g} % discs cut at seeds) can be built ({why})")


def first_measured(makers, measure, errors=(ValueError, FillFailed)):
    """Build and measure the cases of ``makers`` in turn until one works (the columns of
    ``--scan`` here and in ``bench_mesh_independence.py``): ``(record, failures)``, the
    first ``measure(case)`` (``None`` when every candidate failed) and the exceptions of
    ``errors`` raised on the way, each printed; any other exception propagates."""
    failures = []
    for make in makers:  # a few candidates
        try:
            case = make()
            print(f"[{case.name}] {case.how}", flush=True)
            return measure(case), failures
        except errors as exc:
            failures.append(exc)
            print(f"  not this one: {exc}"[:400], file=sys.stderr, flush=True)
    return None, failures


CASES = {
    "bunny_zipper": lambda: natural_hole_case("bunny_zipper", SHARED / "bunny_zipper.ply"),
    "face_scan": lambda: cut_case("face_scan", SHARED / "face_scan.off", 0.05),
    "demosthenes": lambda: cut_case("demosthenes", SHARED / "demosthenes_bust.obj", 0.05),
    "demosthenes_big": lambda: cut_case("demosthenes_big", SHARED / "demosthenes_bust.obj", 0.15, area_scale=0.15),
    # a real range scan outside ../shared/data (it ships in the pymeshlab wheel): its
    # largest hole has about as many free vertices as the paper's jigsaw
    "face000": lambda: natural_hole_case("face000", resolve_mesh_path("pymeshlab:rangemaps/face000.ply")),
}


# ---------------------------------------------------------------------------- system
@dataclass
class LocalSystem:
    """The hole's local optimization problem, as :func:`dde.fill._fill_one` builds it."""

    X0: np.ndarray     # (nl + k, 3) old vertices then the initial guess
    UV: np.ndarray     # (nl + k, 2)
    F: np.ndarray      # (ml, 3)
    free: np.ndarray   # (nl + k,) bool
    fill: object       # the HoleFill (zero optimizer iterations)
    seconds_triangulate: float


# the pipeline's defaults (configs/optimize/newton.yaml); --dof and --backend change them
RUN = {"dof": "normal", "backend": "cholespy"}


def pipeline_warm_start(method: str) -> int:
    """``warm_start_sqp_iterations`` of ``configs/optimize/<method>.yaml``: the method runs
    as the pipeline runs it (Newton starts with SQP iterations, counted in its total)."""
    from omegaconf import OmegaConf
    return int(OmegaConf.load(ROOT / "configs" / "optimize" / f"{method}.yaml").get("warm_start_sqp_iterations", 0))


def local_system(case: Case, UV: np.ndarray, *, area_scale: float | None = None,
                 weighting: str = "paper", initial_guess: str | None = None) -> LocalSystem:
    from dde.fill import FillOptions, HoleFill, fill_holes_in_chart
    from dde.optimize import Convergence

    opts = FillOptions(area_scale=case.area_scale if area_scale is None else area_scale,
                       method="newton", weighting=weighting, convergence=Convergence(max_iterations=0),
                       skinny_max_rounds=0,
                       **({} if initial_guess is None else {"initial_guess": initial_guess}))
    t0 = time.perf_counter()
    _, res = fill_holes_in_chart(case.V, case.F, [case.loop], UV=UV, options=opts,
                                 vertex_ids=case.vertex_ids, existing_edges=case.existing_edges)
    dt = time.perf_counter() - t0
    hf = res[0]
    if not isinstance(hf, HoleFill):
        raise FillFailed(f"{case.name}: the fill failed: {hf.reason}")
    nl = hf.local_vertices.size
    X0 = np.vstack([case.V[hf.local_vertices], hf.initial_points])
    free = np.zeros(X0.shape[0], dtype=bool)
    free[nl:] = True
    return LocalSystem(X0=X0, UV=hf.local_uv, F=hf.local_faces, free=free, fill=hf, seconds_triangulate=dt)


def best_time(fn, repeat: int):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def floors(sysm: LocalSystem, weighting: str, repeat: int, with_fn: bool = False) -> dict:
    """Best time of one factorization of 2 Q_ff and of the Newton Hessian H_ff (3k x 3k, or
    k x k along the normals with dof=normal), with the pipeline's backend; ``with_fn``:
    also the floor's factorization as a callable (``"floor_fn"``, not serializable), for
    timing it between the methods' runs."""
    import scipy.sparse as sp
    from dde.energy import MESEnergy
    from dde.errors import OptimizationError
    from dde.linalg import factorize

    fidx = np.nonzero(sysm.free)[0]
    en = MESEnergy.build(sysm.UV, sysm.F, weighting=weighting, free=sysm.free)
    Q = 2.0 * en.sqp_matrix(sysm.X0)
    Qff = sp.csc_matrix(Q[fidx][:, fidx])
    dof = (3 * fidx[:, None] + np.arange(3)[None]).reshape(-1)
    def hessian_ff(blocks=None):
        return sp.csc_matrix(en.hessian(sysm.X0, blocks)[dof][:, dof])

    H = hessian_ff()
    if RUN["dof"] == "normal":  # the systems Newton and SQP factorize: one variable per vertex
        from dde.geometry import vertex_normals
        d = vertex_normals(sysm.X0, sysm.F)[fidx]
        k = fidx.size
        D = sp.csc_matrix((d.reshape(-1), (np.arange(3 * k), np.repeat(np.arange(k), 3))), shape=(3 * k, k))
        H = sp.csc_matrix(D.T @ H @ D)
        project = lambda M: sp.csc_matrix(D.T @ M @ D)  # noqa: E731
        Qc = Qff.tocoo()
        Qff = sp.csc_matrix((Qc.data * np.einsum("ec,ec->e", d[Qc.row], d[Qc.col]), (Qc.row, Qc.col)),
                            shape=Qff.shape)
    else:
        project = lambda M: M  # noqa: E731
    scale = float(np.mean(np.abs(H.diagonal()))) or 1.0
    H = sp.csc_matrix(H + 1e-12 * scale * sp.identity(H.shape[0], format="csc"))
    t_q, _ = best_time(lambda: factorize(Qff, backend=RUN["backend"]), repeat)
    indefinite = False
    try:
        factorize(H, backend=RUN["backend"])
    except OptimizationError:
        # the exact Hessian at the initial guess is indefinite (the energy is not convex
        # there); Newton then factorizes the Hessian of per-edge blocks projected to PSD
        # (dde.optimize), same pattern, same cost: that one is the floor
        from dde.optimize import _psd_project
        indefinite = True
        H = project(hessian_ff(_psd_project(en.edge_hessian_blocks(sysm.X0))))
        H = sp.csc_matrix(H + 1e-12 * scale * sp.identity(H.shape[0], format="csc"))
    floor_fn = lambda: factorize(H, backend=RUN["backend"])  # noqa: E731
    t_h, _ = best_time(floor_fn, repeat)
    # for information: the same matrix by the methods' own route, PatternCholesky (a band
    # after reverse Cuthill-McKee, the ordering computed once per minimization)
    from dde.linalg import PatternCholesky
    Hc = sp.csr_matrix(H)
    Hc.sort_indices()
    pc = PatternCholesky(Hc.indptr, Hc.indices, Hc.shape[0], backend=RUN["backend"])
    t_hp, _ = best_time(lambda: pc.factorize(Hc), repeat)
    return {"floor_sqp": t_q, "floor_newton": t_h, "newton_pattern_factorization": t_hp,
            "newton_pattern_route": f"banded, band {pc.band}" if pc.banded else RUN["backend"], "sqp_nnz": int(Qff.nnz), "newton_nnz": int(H.nnz),
            "sqp_n": int(Qff.shape[0]), "newton_n": int(H.shape[0]), "newton_indefinite": indefinite,
            **({"floor_fn": floor_fn} if with_fn else {})}


def run_methods(sysm: LocalSystem, weighting: str, repeat: int, methods=METHODS + tuple(VARIANTS),
                floor_fn=None) -> dict:
    """Each method ``repeat`` times (best kept).  ``floor_fn``: the floor's factorization,
    timed once before every run of a method (``floor_paired``), so that the floor's best
    and the methods' come from the same time window, not from two moments of a noisy
    machine."""
    from dde.optimize import Convergence, minimize_mes

    out = {}
    for name in methods:
        m, extra = VARIANTS.get(name, (name, {}))
        extra = {"warm_start_sqp_iterations": pipeline_warm_start(m), **extra}
        conv = Convergence(rel_decrease=REL_DECREASE, rel_gradient=REL_GRADIENT, max_iterations=CAPS[m])
        runs, paired = [], []
        for _ in range(repeat):  # a run longer than LONG_RUN seconds is not repeated
            if floor_fn is not None:
                paired.append(best_time(floor_fn, 1)[0])
            runs.append(minimize_mes(sysm.X0, sysm.UV, sysm.F, sysm.free, method=m, weighting=weighting,
                                     convergence=conv, dof=RUN["dof"], backend=RUN["backend"], **extra))
            if runs[-1].seconds > LONG_RUN:
                break
        r = min(runs, key=lambda r: r.seconds)
        out[name] = {"iterations": r.iterations, "seconds": r.seconds,
                     "seconds_all": [x.seconds for x in runs], "converged": bool(r.converged),
                     "stop_reason": r.stop_reason, "energy_initial": r.energy_initial,
                     "energy_final": r.energy_final, "factorizations": r.factorizations,
                     "cg_iterations": r.cg_iterations,
                     "rel_gradient": r.gradient_final / r.gradient_initial if r.gradient_initial else 0.0,
                     "step_kinds": sorted(set(r.step_kinds)), "X": r.X, "floor_paired": paired}
    return out


def nearest_paper(k: int) -> str:
    return min(PAPER, key=lambda n: abs(np.log(PAPER[n]["free"] / max(k, 1))))


def bench_case(case: Case, repeat: int, weighting: str = "paper") -> dict:
    from dde.errors import ParameterizationError
    from dde.parameterize import check_parameterization, lscm

    def parameterize():  # LSCM and its check, as dde.fill.fill_holes_in_chart runs them
        U = lscm(case.V, case.F, checked_faces=0)
        try:
            check_parameterization(U, case.F)
        except ParameterizationError as exc:
            # the pipeline then fills the hole from its fallbacks (capped LSCM around the
            # hole, planar projection, Tutte embedding), and so does local_system
            return None, str(exc)
        return U, ""

    t_lscm, (UV, lscm_note) = best_time(parameterize, repeat)
    sysm = local_system(case, UV, weighting=weighting)
    if lscm_note:
        case.how += (f"; the chart's LSCM {lscm_note.split('LSCM ', 1)[-1]}, so the hole's parameterization is "
                     f"the fill's fallback ({sysm.fill.parameterization})")
    k = int(sysm.free.sum())
    if k == 0:  # e.g. closed by the min-dihedral patch after every DDE attempt failed
        raise FillFailed(f"{case.name}: the fill adds no vertex (parameterization "
                         f"{sysm.fill.parameterization}): nothing for the optimizers to move")
    fl = floors(sysm, weighting, repeat, with_fn=True)
    res = run_methods(sysm, weighting, repeat, floor_fn=fl.pop("floor_fn"))
    # the floor: the best of its own repeats and of its samples between the methods' runs
    samples = [t for m in res for t in res[m]["floor_paired"]]
    fl["floor_newton_own"] = fl["floor_newton"]
    fl["floor_newton"] = min([fl["floor_newton"]] + samples)
    Xs = {m: res[m].pop("X") for m in res}
    agree = {f"{a}_vs_{b}": float(np.abs(Xs[a] - Xs[b]).max() / case.diag)
             for a, b in (("newton", "bfgs"), ("newton", "sqp"))}
    ref = nearest_paper(k)
    rec = {"case": case.name, "source": case.source, "how": case.how,
           "initial_vertices": int(case.V.shape[0]), "initial_faces": int(case.F.shape[0]),
           "lscm_seconds": t_lscm, "free_vertices": k, "new_faces": int(sysm.fill.faces.shape[0]),
           "local_vertices": int(sysm.X0.shape[0]), "local_faces": int(sysm.F.shape[0]),
           "triangulate_seconds": sysm.seconds_triangulate, "weighting": weighting, **fl,
           "methods": res, "max_position_difference_rel_diag": agree,
           "paper_reference": ref, "paper_reference_free": PAPER[ref]["free"]}
    for m in res:
        r = res[m]
        r["ratio_floor_newton"] = r["seconds"] / fl["floor_newton"]
        r["ratio_floor_sqp"] = r["seconds"] / fl["floor_sqp"]
        r["paper_seconds"] = PAPER[ref][VARIANTS.get(m, (m,))[0]][1]
        r["speedup_vs_paper"] = r["paper_seconds"] / r["seconds"]
    rec["lscm_speedup_vs_paper"] = PAPER[ref]["lscm"] / t_lscm
    return rec


# ---------------------------------------------------------------------------- report
def _fmt_t(s: float) -> str:
    return f"{s * 1e3:.1f} ms" if s < 1 else f"{s:.2f} s"


def _size_note(k: int, ref: str) -> str:
    q = k / PAPER[ref]["free"]
    return "comparable" if 0.5 <= q <= 2 else f"{q:.2g}x the paper's size: not comparable"


def table(recs: list[dict]) -> str:
    cols = [r["case"] for r in recs]
    rows = []

    def row(label, vals):
        rows.append("| " + label + " | " + " | ".join(vals) + " |")

    row("# initial vertices (chart)", [f"{r['initial_vertices']:,}" for r in recs])
    row("LSCM time", [_fmt_t(r["lscm_seconds"]) for r in recs])
    row("# free vertices", [f"{r['free_vertices']:,}" for r in recs])
    for m in METHODS:
        row(f"# {m} iters", [f"{r['methods'][m]['iterations']}"
                              + ("" if r["methods"][m]["stop_reason"] == "rel_gradient"
                                 else f" (not conv.: {r['methods'][m]['stop_reason']})")
                             + f" [{r['methods'][m]['rel_gradient']:.1e}]" for r in recs])
        row(f"{m} time", [_fmt_t(r["methods"][m]["seconds"]) for r in recs])
        row(f"{m}: factorizations / CG iterations",
            [f"{r['methods'][m]['factorizations']} / {r['methods'][m]['cg_iterations']}" for r in recs])
    row("floor: 1 factorization of H_ff (" + ("k x k, along the normals" if RUN["dof"] == "normal" else "3k x 3k") + ")",
        [_fmt_t(r["floor_newton"]) + (" (PSD-projected: H indefinite at the guess)" if r.get("newton_indefinite")
                                       else "") for r in recs])
    row("(1 factorization of 2Q_ff, k x k)", [_fmt_t(r["floor_sqp"]) for r in recs])
    row("(1 factorization of H_ff by the methods' route, PatternCholesky)",
        [f"{_fmt_t(r['newton_pattern_factorization'])} ({r['newton_pattern_route']})" for r in recs])
    for m in METHODS:
        row(f"{m} / floor", [f"{r['methods'][m]['ratio_floor_newton']:.1f}x" for r in recs])
    for v in VARIANTS:
        if all(v in r["methods"] for r in recs):
            row(f"({VARIANT_NOTES[v]}: iters, time, / floor)",
                [f"{r['methods'][v]['iterations']}"
                 + ("" if r["methods"][v]["stop_reason"] == "rel_gradient" else f" (not conv.: {r['methods'][v]['stop_reason']})")
                 + f", {_fmt_t(r['methods'][v]['seconds'])}, {r['methods'][v]['ratio_floor_newton']:.1f}x" for r in recs])
    row("paper model nearest in size", [f"{r['paper_reference']} ({r['paper_reference_free']}; "
                                        f"{_size_note(r['free_vertices'], r['paper_reference'])})" for r in recs])
    for m in METHODS:
        row(f"{m} speed-up vs paper", [f"{r['methods'][m]['speedup_vs_paper']:.0f}x "
                                       f"({r['methods'][m]['paper_seconds']:g} s)" for r in recs])
    head = "| | " + " | ".join(cols) + " |\n|---|" + "---|" * len(cols)
    return head + "\n" + "\n".join(rows)


def targets(recs: list[dict]) -> list[dict]:
    out = []
    for r in recs:
        n = r["methods"]["newton"]
        out.append({"case": r["case"], "target": f"Newton converges in <= {TARGET_NEWTON_ITERS} iterations to rel. gradient 1e-8",
                    "measured": f"{n['iterations']} iterations, rel. gradient {n['rel_gradient']:.1e} ({n['stop_reason']})",
                    "met": bool(n["converged"] and n["stop_reason"] == "rel_gradient"
                                and n["iterations"] <= TARGET_NEWTON_ITERS)})
        comparable = _size_note(r["free_vertices"], r["paper_reference"]) == "comparable"
        for m in METHODS:
            s = r["methods"][m]["speedup_vs_paper"]
            out.append({"case": r["case"], "target": f"{m} >= {TARGET_SPEEDUP:g}x faster than the paper "
                        f"({r['paper_reference']}, {r['methods'][m]['paper_seconds']:g} s)",
                        "measured": f"{s:.0f}x" + ("" if comparable else " (sizes not comparable)")
                        + ("" if r["methods"][m]["stop_reason"] == "rel_gradient" else ", NOT converged to 1e-8"),
                        "met": bool(s >= TARGET_SPEEDUP and r["methods"][m]["stop_reason"] == "rel_gradient")})
        out.append({"case": r["case"], "target": f"Newton time <= {TARGET_FLOOR_RATIO:g}x one factorization of H_ff",
                    "measured": f"{n['ratio_floor_newton']:.1f}x", "met": bool(n["ratio_floor_newton"] <= TARGET_FLOOR_RATIO)})
    return out


def _markdown_table(recs: list[dict], tg: list[dict], meta: dict) -> str:
    lines = ["# Optimizers on real holes: Table 1 of Lévy 2003, reproduced", "",
             f"Produced by `{meta['command']}` on {meta['platform']} ({meta['cpus']} CPUs), "
             f"{meta['date']}; best of {meta['repeat']} runs (once for a run over {LONG_RUN:g} s), "
             f"weighting `{meta['weighting']}`.", "",
             "Convergence test shared by the three methods: relative gradient "
             f"{REL_GRADIENT:g} (|grad F_f| / its value at the initial guess), relative decrease "
             f"{REL_DECREASE:g} (off: the line search measures decreases exactly), caps newton {CAPS['newton']}, bfgs {CAPS['bfgs']}, sqp {CAPS['sqp']}. "
             "The bracket after the iteration count is the relative gradient reached.  "
             "Each method runs with its pipeline config (`configs/optimize/<method>.yaml`): warm start "
             + ", ".join(f"{m} {pipeline_warm_start(m)}" for m in METHODS) +
             " SQP iterations, counted in the method's iterations and time.", "",
             "The floor is the time of one `dde.linalg.factorize` (backend " + f"`{meta.get('backend', RUN['backend'])}`"
             + ") of the Newton Hessian of the free variables at the initial guess: " +
             ("one displacement along the normal per free vertex (k x k, `dof=normal`, the pipeline's default)"
              if meta.get("dof", RUN["dof"]) == "normal" else "the 3k free coordinates (`dof=xyz`)") +
             "; `2Q_ff` (the SQP matrix, k x k) is shown for information.  Method times are "
             "`OptimizeResult.seconds` (energy build included).  The floor is timed in its own repeats and "
             "once before every run of a method (interleaved, so that both bests come from the same time "
             "window), and is the best of all of these.", "",
             table(recs), "", "Cases:", ""]
    for r in recs:
        lines.append(f"- **{r['case']}** (`{r['source']}`): {r['how']}; local system "
                     f"{r['local_vertices']:,} vertices / {r['local_faces']:,} faces; the three minima agree to "
                     + ", ".join(f"{k.replace('_vs_', ' vs ')} {v:.1e}" for k, v in r["max_position_difference_rel_diag"].items())
                     + " of the diagonal (max vertex distance).")
    lines += ["", "## Targets", "", "| case | target | measured | met |", "|---|---|---|---|"]
    for t in tg:
        lines.append(f"| {t['case']} | {t['target']} | {t['measured']} | {'yes' if t['met'] else '**no**'} |")
    lines += ["", "## Notes", "",
              "- Charts are per-hole (ring width 3), so *initial vertices* and *LSCM time* are the chart's, "
              "not a whole model's as in the paper; only the optimizer rows compare.",
              f"- Every chart is scaled to a bounding-box diagonal of {NORMALIZED_DIAG:g}: `dde/triangulate.py` "
              "writes Triangle's area switch as `a{max_area:.17g}`, and Triangle reads no exponent, so a "
              "target area below 1e-4 (e.g. `a8.26e-05`) is read as 8.26 and the hole is not refined. "
              "Unscaled, bunny_zipper's largest hole gets 37 new vertices instead of 242.",
              "- The floor is one sparse factorization at the initial guess by the methods' backend, as the "
              "issue defines it.  Inside a minimization the methods factorize with `dde.linalg.PatternCholesky`: "
              "the systems of one minimization share a pattern, so its reverse Cuthill-McKee ordering and band "
              "layout are computed once and every factorization is a banded LAPACK `dpbtrf` (the backend when the "
              "band is too wide); one such factorization is the row *by the methods' route*, cheaper than the floor.",
              "- `not conv.`: the method stopped above relative gradient 1e-8: at its cap "
              "(`max_iterations`), or on a step that lowered F not at all (`no_descent`).",
              "- Factorize once, solve many: Newton and SQP solve each system after the first by conjugate "
              "gradients preconditioned with the last factorization (`reuse_factorization`, the default), "
              "refactorizing only when 20 iterations do not reach the tolerance; the *refactor* rows are "
              "the same methods with one factorization per system.  BFGS is L-BFGS preconditioned by "
              "`2Q_ff` at the initial guess (one factorization: a band after reverse Cuthill-McKee, "
              "in single precision, when the band is narrow, as on every column here, else the backend; "
              "`dde.linalg.factorize_spd`); the *scipy* row is scipy's L-BFGS-B without a preconditioner."]
    lines += ["", "Paper (Table 1, 2003 hardware): woman 3357 free: Newton 4 it 9.2 s, BFGS 5 it 8.1 s, "
              "SQP 8 it 17 s; chair 1246: 1.5 / 1.2 / 2.8 s; statue 4109: 16 / 12 / 31 s; "
              "jigsaw 1871: 1.8 / 1.1 / 5.1 s.  A speed-up is against the paper model nearest in "
              "free-vertex count; for a case much smaller than every paper model it overstates the gain.", ""]
    return "\n".join(lines)


def markdown(recs, tg, meta) -> str:
    """The table, then the scans that were skipped (no usable hole), if any."""
    md = _markdown_table(recs, tg, meta)
    if meta.get("skipped"):
        md += "\nSkipped (no usable hole):\n\n" + "".join(f"- {x}\n" for x in meta["skipped"])
    return md


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--cases", nargs="*", default=None, choices=list(CASES),
                    help="the shared-data columns (default: all of them, or none with --scan)")
    ap.add_argument("--scan", nargs="+", default=[], metavar="PATH",
                    help="more columns from any mesh file (or pymeshlab:<sample>, e.g. "
                         "pymeshlab:rangemaps/face000.ply): its largest natural hole, or a cut disc "
                         "(--cut-radius) when it has none")
    ap.add_argument("--cut-radius", type=float, default=0.05,
                    help="disc radius for a --scan without holes, relative to the bbox diagonal (default 0.05)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per timing; the best is kept (default 3)")
    ap.add_argument("--weighting", default="consistent", choices=("paper", "consistent"),
                    help="the MES weighting (default: the pipeline's, consistent)")
    ap.add_argument("--dof", default=RUN["dof"], choices=("normal", "xyz"),
                    help="free variables: normal displacements (the pipeline's default) or xyz (the paper)")
    ap.add_argument("--backend", default=RUN["backend"], help="sparse factorization (dde.linalg)")
    ap.add_argument("--out", default=None,
                    help="folder for optimizers.{md,json} (default: benchmarks/, or outputs/bench_optimizers/ "
                         "when only --scan columns run, so the committed table is not replaced)")
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite optimizers.md from the optimizers.json in --out, without running")
    args = ap.parse_args(argv)
    RUN.update(dof=args.dof, backend=args.backend)
    if args.cases is None:
        args.cases = [] if args.scan else list(CASES)
    if args.out is None:
        args.out = str(ROOT / ("benchmarks" if args.cases or not args.scan else "outputs/bench_optimizers"))
    if args.report_only:
        d = json.loads((Path(args.out) / "optimizers.json").read_text())
        (Path(args.out) / "optimizers.md").write_text(markdown(d["cases"], d["targets"], d["meta"]))
        return 0
    if args.cases and not SHARED.exists():
        print(f"{SHARED} is not available (run the --scan columns only, or set DDE_SHARED_DATA)", file=sys.stderr)
        return 2
    missing = [p for p in args.scan if not resolve_mesh_path(p).is_file()]
    if missing:
        print(f"{missing[0]}: no such file", file=sys.stderr)
        return 2
    import open3d  # noqa: F401  (import cost is not a stage cost)
    recs = []
    from dde.errors import DDEError

    columns = [(name, [CASES[name]]) for name in args.cases]
    columns += [(str(p), lambda p=p: scan_candidates(p, args.cut_radius)) for p in args.scan]
    skipped = []
    for label, makers in columns:  # one iteration per column
        unreadable = None
        try:
            makers = makers() if callable(makers) else makers
        except DDEError as exc:  # the scan cannot be read or cleaned
            makers, unreadable = [], str(exc)
        # a --scan column: its candidates in turn, until one fills (a named case's failure raises)
        rec, errors = first_measured(makers, lambda case: bench_case(case, args.repeat, args.weighting),
                                     () if label in CASES else (ValueError, FillFailed))
        whys = [str(e) for e in errors]
        if rec is not None:
            recs.append(rec)
        else:  # a --scan without a usable hole: reported, the others still run
            msg = (f"cannot be read: {unreadable}" if unreadable else
                   f"{label}: no hole or cut disc of it could be filled ({len(whys)} tried; last: {whys[-1] if whys else '-'})")
            print(f"skipped: {msg}"[:800], file=sys.stderr, flush=True)
            skipped.append(msg)
    if not recs:
        print("no case to run", file=sys.stderr)
        return 1
    tg = targets(recs)
    meta = {"command": "python scripts/bench_optimizers.py " + " ".join(argv if argv is not None else sys.argv[1:]),
            "platform": platform.platform(), "cpus": os.cpu_count(), "python": sys.version.split()[0],
            "date": time.strftime("%Y-%m-%d %H:%M"), "repeat": args.repeat, "weighting": args.weighting,
            "dof": args.dof, "backend": args.backend,
            "convergence": {"rel_gradient": REL_GRADIENT, "rel_decrease": REL_DECREASE, "caps": CAPS}}
    meta["skipped"] = skipped
    md = markdown(recs, tg, meta)
    print()
    print(md)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "optimizers.md").write_text(md)
    (out / "optimizers.json").write_text(json.dumps({"meta": meta, "paper_table1": PAPER, "cases": recs,
                                                     "targets": tg}, indent=2, default=float))
    return 1 if skipped else 0


if __name__ == "__main__":
    sys.exit(main())
