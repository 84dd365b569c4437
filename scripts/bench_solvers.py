#!/usr/bin/env python
"""Compare the sparse backends of :func:`dde.linalg.factorize` on the project's real matrices.

Matrices:

* ``laplacian``: ``-L + 1e-8 I``, L the cotangent Laplacian of a real scan
  (default ``/work/shared/data/bunny_zipper.ply``, 35k vertices), unreferenced vertices
  dropped first;
* ``sqp`` and ``hessian``: the SQP matrix ``2 Q_ff`` (restricted to the free vertices)
  and Newton's Hessian ``H_ff + 1e-12 mean|diag H| I`` (restricted to the 3k free dofs
  ``3 v + c``, the regularization of :mod:`dde.optimize`) of a large synthetic hole fill:
  a unit disc triangulated by Triangle (``pqa0.0002Q``), the faces whose centroid lies
  within radius 0.6 removed, lifted by ``z = 0.3 sin(1.5 x) cos(y)`` and filled by
  :func:`dde.fill.fill_holes_in_chart`.  The Hessian is taken at the filled (optimized)
  positions;
* ``sqp_small``, ``hessian_small``: the same matrices for a small hole (radius 0.35 in a ``pqa0.002``
  disc, about 200 new vertices), the size of the per-hole charts of real scans.

For every backend, the median of ``--repeats`` runs of the factorization and of one solve
with 3 right-hand sides, the relative residual ``|A x - b| / |b|`` and the relative
difference from SuperLU's solution (one untimed warm-up first; each backend's runs are
consecutive).  All ratios come from the same run.  A backend whose
package does not import is listed as not installed, with the reason.

Writes ``benchmarks/solvers.json`` and ``benchmarks/solvers.md`` (``--out``).

``--lscm`` compares, instead, the LSCM solves of step 1 (§2.1) on the global charts the
pipeline builds (holes and charts stages, default config) for a 2 % cut of each of
``--lscm-meshes`` (``scripts/accuracy_cases.py``, first seed): ``igl.lscm`` as
:func:`dde.parameterize.lscm` calls it, against the same minimizer solved by the project's
own code, :func:`~dde.parameterize.lscm_matrix` and
:func:`~dde.parameterize.lscm_pinned_solve` (normal equations of the free coordinates,
factorized by each backend of :func:`dde.linalg.factorize`), with the same two pinned
vertices.  Best of ``--repeats`` runs each, after a warm-up; the largest coordinate
difference from ``igl.lscm`` relative to its largest coordinate.  Writes
``benchmarks/solvers_lscm.json`` and ``benchmarks/solvers_lscm.md``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from importlib import metadata
from pathlib import Path

import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dde import linalg  # noqa: E402
from dde.errors import OptimizationError  # noqa: E402

BACKENDS = [b for b in linalg.BACKENDS if b != "auto"]
PACKAGES = {"superlu": "scipy", "cholespy": "cholespy", "cholmod": "scikit-sparse", "cvxopt": "cvxopt"}


def laplacian_matrix(path: Path):
    from dde.laplacian import cotangent_laplacian
    from stages.io import read_mesh

    V, F, _, _ = read_mesh(path)
    used = np.unique(F)
    remap = np.full(V.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    V, F = V[used], remap[F]
    L = cotangent_laplacian(V, F)
    A = (-L + 1e-8 * sp.identity(V.shape[0])).tocsr()
    return A, f"-L + 1e-8 I, cotangent Laplacian of {path.name} ({V.shape[0]} vertices)"


def _lifted_disc_with_hole(max_area: float, r_hole: float, segments: int):
    import triangle

    t = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    P = np.c_[np.cos(t), np.sin(t)]
    S = np.c_[np.arange(segments), (np.arange(segments) + 1) % segments]
    T = triangle.triangulate({"vertices": P, "segments": S}, f"pqa{max_area}Q")
    UV, F = np.asarray(T["vertices"], float), np.asarray(T["triangles"], np.int64)
    F = F[np.linalg.norm(UV[F].mean(axis=1), axis=1) >= r_hole]
    used = np.unique(F)
    remap = np.full(UV.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    UV, F = UV[used], remap[F]
    V = np.c_[UV, 0.3 * np.sin(1.5 * UV[:, 0]) * np.cos(UV[:, 1])]
    return V, F


def hole_fill_matrices(max_area: float, r_hole: float, max_iterations: int, segments: int = 160,
                       area_scale: float = 1.0):
    """``(2 Q_ff, H_ff + reg I, description)`` of one filled synthetic hole."""
    from dde.energy import MESEnergy
    from dde.fill import FillOptions, HoleFill, fill_holes_in_chart
    from dde.optimize import Convergence, _free_dofs
    from dde.topology import boundary_loops

    V, F = _lifted_disc_with_hole(max_area, r_hole, segments)
    loop = boundary_loops(F, V.shape[0])[1].vertices  # longest first: [0] is the rim
    opt = FillOptions(area_scale=area_scale, convergence=Convergence(max_iterations=max_iterations))
    t0 = time.perf_counter()
    _, (hf,) = fill_holes_in_chart(V, F, [loop], options=opt)
    t_fill = time.perf_counter() - t0
    if not isinstance(hf, HoleFill):
        raise SystemExit(f"bench_solvers: the synthetic hole was not filled: {hf.reason}")
    X = np.vstack([V[hf.local_vertices], hf.points])
    n, k = X.shape[0], hf.points.shape[0]
    free = np.zeros(n, dtype=bool)
    free[n - k:] = True
    fidx = np.nonzero(free)[0]
    energy = MESEnergy.build(hf.local_uv, hf.local_faces, free=free)
    Q = 2.0 * energy.sqp_matrix(X)[fidx][:, fidx]
    dof = _free_dofs(fidx)
    H = energy.hessian(X)[dof][:, dof].tocsr()
    H = (H + 1e-12 * float(np.mean(np.abs(H.diagonal()))) * sp.identity(dof.size)).tocsr()
    where = (f"hole of {k} new vertices ({hf.local_faces.shape[0]} local faces), "
             f"{hf.optimizer.iterations} SQP iterations, fill {t_fill:.1f} s")
    return Q.tocsr(), H, where


def _superlu_symmetric(A):
    """SuperLU with options for a symmetric matrix with a positive diagonal; not a backend."""
    import scipy.sparse.linalg as sla

    lu = sla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                  options={"SymmetricMode": True})
    return lu.solve


VARIANT = "superlu-symmetric"  # extra row: scipy's splu with symmetric ordering, no pivoting
# extra row: dde.linalg.PatternCholesky, the optimizers' route for the systems of one
# minimization: its ordering and band layout made once (untimed, its set-up time kept
# apart), then one banded factorization per matrix
PATTERN = "pattern-banded"


def bench_matrix(A: sp.csr_matrix, repeats: int, rng: np.random.Generator) -> dict:
    """Time every backend on ``A``: one untimed warm-up, then ``repeats`` consecutive runs
    of the backend alone, median kept.  (Interleaving the backends would charge each one
    for the previous one's spinning OpenMP threads: system CHOLMOD links libgomp.)"""
    b = rng.standard_normal((A.shape[0], 3))
    rows, factorizers, times = {}, {}, {}
    for name in BACKENDS:
        if linalg.is_available(name):
            factorizers[name] = (lambda M, name=name: linalg.factorize(M, backend=name))
        else:
            err = linalg._import(name)
            rows[name] = {"status": "not installed", "reason": f"{type(err).__name__}: {err}"}
    factorizers[VARIANT] = _superlu_symmetric
    Ac = sp.csr_matrix(A, copy=True)
    Ac.sum_duplicates()  # canonical: sorted, no duplicates
    t0 = time.perf_counter()
    pc = linalg.PatternCholesky(Ac.indptr, Ac.indices, Ac.shape[0], backend="cholespy")
    pattern_setup = time.perf_counter() - t0
    factorizers[PATTERN] = lambda M, pc=pc, Ac=Ac: pc.factorize(Ac)
    solutions = {}
    for name, fac in factorizers.items():
        if name in rows:
            continue
        try:
            fac(A)(b)  # warm-up: imports, first-touch allocations
            for _ in range(repeats):
                t0 = time.perf_counter()
                solve = fac(A)
                t1 = time.perf_counter()
                x = solve(b)
                t2 = time.perf_counter()
                times.setdefault(name, []).append((t1 - t0, t2 - t1))
        except (OptimizationError, RuntimeError) as exc:
            rows[name] = {"status": "failed", "reason": f"{type(exc).__name__}: {exc}"}
            continue
        solutions[name] = x
    ref = solutions.get("superlu")
    for name, ts in times.items():
        if name in rows:
            continue
        x = solutions[name]
        rows[name] = {"status": "ok",
                      "factorize_s": statistics.median(t[0] for t in ts),
                      "solve3_s": statistics.median(t[1] for t in ts),
                      "factorize_min_s": min(t[0] for t in ts),
                      "rel_residual": float(np.linalg.norm(A @ x - b) / np.linalg.norm(b)),
                      "rel_diff_vs_superlu": (float(np.linalg.norm(x - ref) / np.linalg.norm(ref))
                                              if ref is not None else None)}
    base = rows.get("superlu", {})
    for r in rows.values():
        if r["status"] == "ok" and base.get("status") == "ok":
            r["speedup_factorize_vs_superlu"] = base["factorize_s"] / r["factorize_s"]
            r["speedup_total_vs_superlu"] = ((base["factorize_s"] + base["solve3_s"])
                                             / (r["factorize_s"] + r["solve3_s"]))
    if rows.get(PATTERN, {}).get("status") == "ok":
        rows[PATTERN]["setup_s"] = pattern_setup
        rows[PATTERN]["route"] = f"banded, bandwidth {pc.band}" if pc.banded else "cholespy (band too wide)"
    order = BACKENDS + [VARIANT, PATTERN]
    return {k: rows[k] for k in order if k in rows}


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def environment() -> dict:
    return {"python": platform.python_version(), "platform": platform.platform(),
            "cpus": os.cpu_count(), "numpy": np.__version__,
            "packages": {b: _version(p) for b, p in PACKAGES.items()},
            "auto": linalg.resolve_backend("auto"), "auto_order": list(linalg.AUTO_ORDER)}


def _fmt(x: float | None, unit: str = "") -> str:
    if x is None:
        return "-"
    if unit == "ms":
        return f"{1e3 * x:.3g}"
    return f"{x:.1e}" if unit == "e" else f"{x:.2f}"


def table(results: dict) -> str:
    head = ("| matrix | n | nnz | backend | factorize (ms) | 3-RHS solve (ms) | rel. residual "
            "| vs SuperLU | factorize speed-up | total speed-up |")
    lines = [head, "|---" * (head.count("|") - 1) + "|"]
    for key, m in results["matrices"].items():
        for name, r in m["backends"].items():
            lead = f"| {key} | {m['n']} | {m['nnz']} | {name} "
            if r["status"] != "ok":
                lines.append(lead + f"| {r['status']} | | | | | |")
                continue
            lines.append(lead + f"| {_fmt(r['factorize_s'], 'ms')} | {_fmt(r['solve3_s'], 'ms')} "
                         f"| {_fmt(r['rel_residual'], 'e')} | {_fmt(r['rel_diff_vs_superlu'], 'e')} "
                         f"| {_fmt(r.get('speedup_factorize_vs_superlu'))}× "
                         f"| {_fmt(r.get('speedup_total_vs_superlu'))}× |")
    return "\n".join(lines)


def markdown(results: dict) -> str:
    env = results["environment"]
    pk = ", ".join(f"{b}: {p} {v}" if v else f"{b}: {p} not installed"
                   for (b, v), p in zip(env["packages"].items(), PACKAGES.values()))
    out = ["# Sparse solver benchmark (`scripts/bench_solvers.py`)", "",
           f"Python {env['python']}, numpy {env['numpy']}, {env['cpus']} CPUs, {env['platform']}.",
           f"Backends: {pk}. Median of {results['repeats']} consecutive runs after a warm-up; speed-ups are SuperLU's time "
           f"over the backend's, measured in the same run; `total` is factorization + one "
           f"3-RHS solve.", "", table(results), ""]
    for key, m in results["matrices"].items():
        out.append(f"- `{key}`: {m['description']}")
        for name, r in m["backends"].items():
            if r["status"] != "ok":
                out.append(f"  - {name}: {r['status']}: {r['reason']}")
    out += ["", f"`{VARIANT}` is not a backend of `dde.linalg.factorize`: scipy's `splu` with "
            "`permc_spec='MMD_AT_PLUS_A'`, `diag_pivot_thresh=0`, `SymmetricMode=True` "
            "(symmetric ordering, no pivoting), for reference.", "",
            f"`{PATTERN}` is `dde.linalg.PatternCholesky`, what Newton and SQP factorize with (a Cholesky "
            "backend given): the systems of one minimization share a sparsity pattern, so its reverse "
            "Cuthill-McKee ordering and band layout are made once per minimization (set-up, untimed above: "
            + "; ".join(f"{k} {1e3 * m['backends'][PATTERN]['setup_s']:.3g} ms, {m['backends'][PATTERN]['route']}"
                        for k, m in results["matrices"].items() if m["backends"].get(PATTERN, {}).get("status") == "ok")
            + ") and every factorization is LAPACK's banded `dpbtrf` (the backend's when the band is too wide).", "",
            f"`backend='auto'` resolves to `{env['auto']}` here "
            f"(order {', '.join(env['auto_order'])}).", ""]
    return "\n".join(out)


def lscm_charts(meshes: list[str], radius: float = 0.02) -> list[tuple]:
    """``(name, V_chart, F_chart, loops)`` of the first chart the pipeline builds for the
    first ``radius`` cut of each mesh (skipped with a message when its scan is absent)."""
    sys.path.insert(0, str(ROOT / "scripts"))
    sys.path.insert(0, str(ROOT / "tests"))
    import accuracy_cases as ac
    from conftest import compose
    from stages import charts, holes as holes_stage
    from stages.state import MeshState

    cfg = compose(["input=bench"])
    out = []
    for name in meshes:  # a few meshes
        try:
            cases, _ = ac.cut_cases(name, (radius,), 1)
        except FileNotFoundError as exc:
            print(f"bench_solvers: {name} skipped: {exc}", file=sys.stderr)
            continue
        c = cases[0]
        st = MeshState(path=Path("bench"), V=np.asarray(c.V_holed, float), F=np.asarray(c.F_holed, np.int64))
        st = holes_stage.run(st, cfg.holes)
        want = {tuple(np.sort(h)) for h in c.holes}
        for L in st.loops:  # the case's holes are filled, the other loops are borders
            L.kind = "hole" if tuple(np.sort(L.vertices)) in want else "border"
        ch = charts.run(st, cfg.charts).charts[0]
        out.append((f"{c.name} ({ch.strategy})", st.V[ch.vertices], ch.F, ch.loops))
    return out


def _best(fn, repeats: int) -> tuple[float, object]:
    """:func:`bench_optimizers.best_time` after one warm-up call."""
    sys.path.insert(0, str(ROOT / "scripts"))
    from bench_optimizers import best_time

    fn()  # warm-up
    return best_time(fn, repeats)


def bench_lscm(charts: list[tuple], repeats: int) -> list[dict]:
    """igl.lscm (through :func:`dde.parameterize.lscm`) against the own pinned solve on
    every chart; times are best of ``repeats``, all in the same run."""
    import igl

    from dde.parameterize import farthest_boundary_pair, lscm, lscm_matrix, lscm_pinned_solve

    rows = []
    for name, V, F, loops in charts:  # a few charts
        i, j = farthest_boundary_pair(V, loops[0].vertices)  # lscm()'s default pins
        pins = np.array([i, j])
        bc = np.array([[0.0, 0.0], [float(np.linalg.norm(V[i] - V[j])), 0.0]])
        t_igl, UV = _best(lambda: lscm(V, F, checked_faces=0, loops=loops), repeats)
        out = igl.lscm(V, F, pins, bc)
        ref = np.asarray(out[0] if isinstance(out, tuple) else out)
        mirrored = bool(np.allclose(UV, ref * [1.0, -1.0]) and not np.allclose(UV, ref))
        t_asm, M = _best(lambda: lscm_matrix(V, F, V.shape[0]).tocsc(), repeats)
        row = {"chart": name, "vertices": int(V.shape[0]), "faces": int(F.shape[0]),
               "boundary_vertices": int(sum(L.vertices.size for L in loops)),
               "igl_lscm_s": t_igl, "assembly_s": t_asm, "mirrored": mirrored, "own": {}}
        for backend in BACKENDS:
            if not linalg.is_available(backend):
                row["own"][backend] = {"status": "not installed"}
                continue
            try:
                t_sol, got = _best(lambda: lscm_pinned_solve(M, pins, bc, backend=backend), repeats)
            except OptimizationError as exc:
                row["own"][backend] = {"status": "failed", "reason": str(exc)}
                continue
            row["own"][backend] = {"status": "ok", "solve_s": t_sol, "total_s": t_asm + t_sol,
                                   "speedup_vs_igl": t_igl / (t_asm + t_sol),
                                   "rel_diff_vs_igl": float(np.max(np.abs(got - ref)) / np.max(np.abs(ref)))}
        rows.append(row)
    return rows


def lscm_table(rows: list[dict]) -> str:
    head = ("| chart | vertices | faces | boundary vertices | igl.lscm (ms) | own: backend "
            "| assembly + solve (ms) | igl.lscm / own | max rel. difference |")
    lines = [head, "|---" * (head.count("|") - 1) + "|"]
    for r in rows:
        for backend, o in r["own"].items():
            lead = (f"| {r['chart']} | {r['vertices']} | {r['faces']} | {r['boundary_vertices']} "
                    f"| {_fmt(r['igl_lscm_s'], 'ms')} | {backend} ")
            if o["status"] != "ok":
                lines.append(lead + f"| {o['status']} | | |")
                continue
            lines.append(lead + f"| {_fmt(r['assembly_s'], 'ms')} + {_fmt(o['solve_s'], 'ms')} "
                         f"| {_fmt(o['speedup_vs_igl'])}× | {_fmt(o['rel_diff_vs_igl'], 'e')} |")
    return "\n".join(lines)


def lscm_markdown(rows: list[dict], repeats: int, cmd: str) -> str:
    env = environment()
    return "\n".join([
        "# LSCM solve: igl.lscm against the own pinned solve (`scripts/bench_solvers.py --lscm`)", "",
        f"`{cmd}`; Python {env['python']}, {env['cpus']} CPUs, {env['platform']}. Best of {repeats} runs "
        "after a warm-up, all in the same run (other jobs shared the machine: compare the ratios, "
        "not the absolute times).", "",
        "`igl.lscm` is timed through `dde.parameterize.lscm` (with its checks); `own` is "
        "`lscm_matrix` (assembly) + `lscm_pinned_solve` (normal equations of the free "
        "coordinates, `dde.linalg.factorize`) with the same two pinned vertices.  The "
        "difference is the largest coordinate difference relative to the largest coordinate.", "",
        lscm_table(rows), "", _lscm_finding(rows), ""])


def _lscm_finding(rows: list[dict]) -> str:
    """One sentence on the measured ratios (which of the two is faster, by how much)."""
    r = [o["speedup_vs_igl"] for row in rows for o in row["own"].values() if o["status"] == "ok"]
    if not r:
        return "No own solve ran."
    who = "igl.lscm" if max(r) < 1 else ("the own solve" if min(r) > 1 else "neither")
    return (f"igl.lscm / own ranges from {min(r):.2f}× to {max(r):.2f}× over these charts and "
            f"backends: {who} is faster on every one of them.") if who != "neither" else (
            f"igl.lscm / own ranges from {min(r):.2f}× to {max(r):.2f}×: neither is faster everywhere.")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="Writes OUT/solvers.json and OUT/solvers.md (with --lscm: OUT/solvers_lscm.json and .md).")
    ap.add_argument("--mesh", type=Path, default=Path("/work/shared/data/bunny_zipper.ply"),
                    help="real scan for the Laplacian case (default: %(default)s)")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per measure (median; default 5)")
    ap.add_argument("--max-area", type=float, default=0.0002,
                    help="Triangle's area bound of the large synthetic disc (default %(default)s)")
    ap.add_argument("--area-scale", type=float, default=1.5,
                    help="FillOptions.area_scale of the large fill (default %(default)s: ~4500 new vertices)")
    ap.add_argument("--sqp-iterations", type=int, default=20,
                    help="SQP iterations of the large fill, for realistic norms (default %(default)s)")
    ap.add_argument("--skip-laplacian", action="store_true", help="only the hole-fill matrices")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks", help="output folder (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the right-hand sides")
    ap.add_argument("--lscm", action="store_true",
                    help="compare igl.lscm with the own LSCM solve instead (see above)")
    ap.add_argument("--lscm-meshes", nargs="+", default=["demosthenes", "face_scan", "bunny_zipper"],
                    help="accuracy_cases mesh names for --lscm (default: %(default)s)")
    args = ap.parse_args(argv)

    if args.lscm:
        from stages.io import write_json, write_text

        rows = bench_lscm(lscm_charts(args.lscm_meshes), args.repeats)
        print(lscm_table(rows))
        cmd = "python scripts/bench_solvers.py " + " ".join(sys.argv[1:] if argv is None else argv)
        write_json(args.out / "solvers_lscm.json", {"repeats": args.repeats, "command": cmd,
                                                    "environment": environment(), "charts": rows})
        write_text(args.out / "solvers_lscm.md", lscm_markdown(rows, args.repeats, cmd))
        print(f"wrote {args.out / 'solvers_lscm.json'} and {args.out / 'solvers_lscm.md'}", file=sys.stderr)
        return 0

    rng = np.random.default_rng(args.seed)
    mats = {}
    if not args.skip_laplacian:
        mats["laplacian"] = laplacian_matrix(args.mesh)
    Q, H, where = hole_fill_matrices(args.max_area, 0.6, args.sqp_iterations,
                                      area_scale=args.area_scale)
    mats["sqp"] = (Q, f"2 Q_ff, SQP matrix of the large synthetic {where}")
    mats["hessian"] = (H, f"Newton Hessian H_ff + 1e-12 mean|diag| I (3 dofs a vertex) of the same {where}")
    Qs, Hs, where_s = hole_fill_matrices(0.002, 0.35, args.sqp_iterations, segments=96)
    mats["sqp_small"] = (Qs, f"2 Q_ff of the small synthetic {where_s}")
    mats["hessian_small"] = (Hs, f"Newton Hessian of the same small {where_s}")

    results = {"repeats": args.repeats, "environment": environment(), "matrices": {}}
    for key, (A, desc) in mats.items():
        print(f"bench_solvers: {key}: n={A.shape[0]} nnz={A.nnz}", file=sys.stderr)
        results["matrices"][key] = {"description": desc, "n": int(A.shape[0]), "nnz": int(A.nnz),
                                    "backends": bench_matrix(A, args.repeats, rng)}
    print(table(results))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "solvers.json").write_text(json.dumps(results, indent=2) + "\n")
    (args.out / "solvers.md").write_text(markdown(results))
    print(f"wrote {args.out / 'solvers.json'} and {args.out / 'solvers.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
