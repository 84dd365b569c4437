"""Resource guards (memory estimate, time budgets, max_new_vertices) and output guards
(the run directory holds every output, the input is never overwritten)."""
from __future__ import annotations

import hashlib
import json
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import DATA, compose, grid

BUNNY = DATA / "bunny_5k_holes.ply"


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-c", "from stages.cli import entry; entry()", *map(str, args)],
                          cwd=cwd, capture_output=True, text=True, timeout=300)


def _sha(p: Path) -> str:
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def _error_line(p) -> str:
    err = [l for l in p.stderr.splitlines() if l.startswith("dde-pipeline: error:")]
    assert p.returncode == 2 and len(err) == 1 and "Traceback" not in p.stderr, (p.returncode, p.stderr)
    return err[0]


def _mes_system(m: int):
    """The SQP matrix 2Q_ff of the MES energy on an m x m grid patch (free interior)."""
    from dde.energy import MESEnergy
    from dde.optimize import _SQPMatrix
    UV, F = grid(m, m, 1.0 / (m - 1), 1.0 / (m - 1))
    V = np.c_[UV, 0.2 * np.sin(3 * UV[:, 0])]
    free = (UV.min(1) > 0.02) & (UV.max(1) < 0.98)
    en = MESEnergy.build(UV, F, weighting="consistent", free=free)
    return _SQPMatrix(en, np.nonzero(free)[0], None)(V).tocsc(), (V, UV, F, free)


# ------------------------------------------------------------------ memory estimate
@pytest.mark.parametrize("m", [60, 120])
def test_the_fill_estimate_bounds_a_minimum_degree_factor_from_above(m):
    """The estimated nnz(L) is at least the fill SuperLU's symmetric minimum-degree
    ordering really makes on an MES system, and at most 1.5 times it."""
    import scipy.sparse.linalg as sla
    from dde.linalg import factor_fill_ratio
    A, _ = _mes_system(m)
    n = A.shape[0]
    lu = sla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    estimate = factor_fill_ratio(n) * (A.nnz + n) / 2
    assert lu.L.nnz <= estimate <= 1.5 * lu.L.nnz


def test_factorize_refuses_a_matrix_above_the_memory_limit_before_factorizing(monkeypatch):
    import dde.linalg as la
    from dde.errors import ResourceError
    A, _ = _mes_system(30)
    est = la.factor_memory_estimate(A, "superlu")
    assert est > 12 * A.nnz

    def never(_):
        raise AssertionError("factorized although the estimate is above the limit")
    monkeypatch.setitem(la._FACTORIZERS, "superlu", never)
    with pytest.raises(ResourceError, match=r"GB \(estimate\), above optimize.max_memory_gb") as exc:
        la.factorize(A, backend="superlu", max_memory_gb=0.5 * est / 1e9)
    assert f"{A.shape[0]}x{A.shape[0]}" in str(exc.value)
    monkeypatch.undo()
    stats: dict = {}
    solve = la.factorize(A, backend="superlu", max_memory_gb=2 * est / 1e9, stats=stats)
    b = np.ones(A.shape[0])
    assert np.allclose(A @ solve(b), b) and stats["memory_estimate_mb"] == est / 1e6


def test_a_hole_whose_solve_is_above_the_memory_limit_is_skipped_with_its_reason(tmp_path):
    from stages.pipeline import run_pipeline
    ok = run_pipeline(compose([f"input={BUNNY}", "report_html=false"]), tmp_path / "ok")
    largest = max(r["memory_estimate_mb"] for h in ok["holes"] for r in [h["optimizer"]] + h["refinements"])
    assert largest > 0 and ok["resources"]["largest_factorization_estimate_mb"] == largest
    assert ok["resources"]["max_memory_gb"] > 0  # auto: 80% of this machine's memory
    rep = run_pipeline(compose([f"input={BUNNY}", "report_html=false", "optimize.max_memory_gb=1e-9"]),
                       tmp_path / "low")
    assert rep["status"] == "ok" and rep["holes"] and not any(h["filled"] for h in rep["holes"])
    assert all("ResourceError" in h["reason"] and "max_memory_gb=1e-09" in h["reason"] for h in rep["holes"])
    assert sorted(s["hole"] for s in rep["resources"]["skipped"]) == sorted(h["id"] for h in rep["holes"])
    assert len(rep["charts"]) == len(ok["charts"])  # refused, not retried in other charts


def test_a_smoothing_solve_above_the_memory_limit_is_one_error_line_naming_the_file(tmp_path):
    run = tmp_path / "run"
    p = _cli(f"input={BUNNY}", f"output_dir={run}", "report_html=false", "smooth=region",
             "optimize.max_memory_gb=1e-9", cwd=tmp_path)
    line = _error_line(p)
    # the sparse route's estimate ("... GB (estimate), above ...") or the band route's exact
    # need ("... would need ... GB, above ..."), on one line with the file and the option
    assert BUNNY.name in line and re.search(r"[0-9.e+-]+ GB( \(estimate\))?, above optimize\.max_memory_gb=1e-09", line)
    rep = json.loads((run / "report.json").read_text())
    assert rep["status"] == "failed" and rep["error"]["type"] == "ResourceError"
    assert not list(run.glob("*_dde.*"))


def test_max_new_vertices_skips_the_hole_without_retrying_it(tmp_path):
    from stages.pipeline import run_pipeline
    rep = run_pipeline(compose([f"input={BUNNY}", "report_html=false", "fill.max_new_vertices=3"]), tmp_path)
    big = [h for h in rep["holes"] if not h["filled"]]
    assert big and all("above max_new_vertices=3" in h["reason"] for h in big)
    assert {s["hole"] for s in rep["resources"]["skipped"]} == {h["id"] for h in big}
    assert all(len([c for c in rep["charts"] if h["id"] in c["holes"]]) == 1 for h in big)  # one chart each


# ------------------------------------------------------------------ time budgets
def test_a_deadline_in_the_past_stops_the_optimizer_before_its_first_step():
    from dde.optimize import Convergence, minimize_mes
    _, (V, UV, F, free) = _mes_system(20)
    X0 = V + 0.01 * np.sin(7 * V[:, [1, 2, 0]]) * free[:, None]
    for method in ("sqp", "newton", "bfgs"):
        r = minimize_mes(X0, UV, F, free, method=method,
                         convergence=Convergence(deadline=time.perf_counter() - 1.0))
        assert r.stop_reason == "time_budget" and r.iterations == 0 and np.array_equal(r.X, X0)
        assert minimize_mes(X0, UV, F, free, method=method).stop_reason != "time_budget"


def _holed_grid():
    UV, F = grid(16, 16)
    V = np.c_[UV, 0.05 * (UV ** 2).sum(1)]
    c = V[F].mean(1)
    return V, F[np.linalg.norm(c[:, :2] - 7.5, axis=1) > 2.0]


def test_the_extrapolate_time_budget_reports_the_borders_left():
    from stages.pipeline import repair_arrays
    V, F = _holed_grid()
    st, rep = repair_arrays(V, F, compose(["input=x.ply", "extrapolate=offset", "extrapolate.time_budget_s=0"]))
    borders = rep["extrapolation"]["borders"]
    assert borders and all(not b["extended"] and "extrapolate.time_budget_s=0" in b["reason"] for b in borders)
    assert {s["border"] for s in rep["resources"]["skipped"]} == {b["id"] for b in borders}
    assert rep["resources"]["time_budget_s"]["extrapolate"] == 0
    st2, _ = repair_arrays(V, F, compose(["input=x.ply", "extrapolate=offset"]))
    assert st2.V.shape[0] > st.V.shape[0]  # without the budget the border is extended


@pytest.mark.parametrize("patching", ["joint", "split"])
def test_the_smooth_time_budget_stops_the_solve_and_keeps_the_input(patching):
    from stages.pipeline import repair_arrays
    V, F = _holed_grid()
    rng = np.random.default_rng(1)
    Vn = V + np.c_[np.zeros((len(V), 2)), 0.05 * rng.standard_normal(len(V))]
    over = ["input=x.ply", "smooth=region", f"smooth.patching={patching}", "chain=[cleanup,holes,smooth,metrics]"]
    st, rep = repair_arrays(Vn, F, compose(over + ["smooth.time_budget_s=0"]))
    sm = rep["smoothing"]
    assert sm["time_budget_used_up"] is True and sm["moved_vertices"] == 0 and np.array_equal(st.V, st.clean_V)
    if patching == "split":
        assert sm["patch_failures"] and all("smooth.time_budget_s=0" in f for f in sm["patch_failures"])
    st2, rep2 = repair_arrays(Vn, F, compose(over))
    assert rep2["smoothing"]["time_budget_used_up"] is False and rep2["smoothing"]["moved_vertices"] > 0


# ------------------------------------------------------------------ the run directory
def test_output_dir_on_the_input_file_is_an_error_and_the_input_is_untouched(tmp_path):
    src = tmp_path / "scan.ply"
    src.write_bytes(BUNNY.read_bytes())
    before = _sha(src)
    line = _error_line(_cli(f"input={src}", f"output_dir={src}", cwd=tmp_path))
    assert "scan.ply" in line and "not a directory" in line and _sha(src) == before


def test_an_output_name_equal_to_the_input_is_refused(tmp_path):
    src = tmp_path / "scan.ply"
    src.write_bytes(BUNNY.read_bytes())
    before = _sha(src)
    line = _error_line(_cli(f"input={src}", f"output_dir={tmp_path}", "save.suffix=''", "report_html=false",
                            cwd=tmp_path))
    assert "refusing to overwrite the input file" in line and _sha(src) == before


def test_a_suffix_that_leaves_the_run_directory_is_refused(tmp_path):
    run = tmp_path / "a" / "run"
    line = _error_line(_cli(f"input={BUNNY}", f"output_dir={run}", "save.suffix=/../../escape",
                            "report_html=false", cwd=tmp_path))
    assert "path separator" in line
    assert not [p for p in tmp_path.rglob("*escape*")]


def _tree(root: Path) -> dict:
    return {p: _sha(p) for p in root.rglob("*") if p.is_file() and not p.is_symlink()}


def test_every_output_stays_in_the_run_directory(tmp_path):
    """A textured OBJ whose MTL reaches its image through ``..``, a run directory given
    through a symbolic link and a ``..`` component, and a symbolic link already at the
    output's name pointing outside: every file written is inside the run directory, the
    link's target and the inputs are untouched."""
    from stages.io import write_png
    scans, img = tmp_path / "scans", tmp_path / "img"
    scans.mkdir()
    img.mkdir()
    write_png(img / "tex.png", np.full((8, 8, 3), 200, dtype=np.uint8))
    (scans / "m.mtl").write_text("newmtl skin\nKd 1 1 1\nmap_Kd ../img/tex.png\n")
    UV, F = grid(6, 6, 0.2, 0.2)
    F = F[np.linalg.norm(UV[F].mean(1) - 0.5, axis=1) > 0.15]
    lines = ["mtllib m.mtl"] + [f"v {u} {v} {0.1 * u * v}" for u, v in UV] + [f"vt {u} {v}" for u, v in UV]
    lines += ["usemtl skin"] + [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in F]
    (scans / "tex scan.obj").write_text("\n".join(lines) + "\n")
    real = tmp_path / "real_runs"
    real.mkdir()
    (tmp_path / "link").symlink_to(real, target_is_directory=True)
    run = real / "r"
    run.mkdir()
    victim = tmp_path / "victim.obj"
    victim.write_text("do not touch\n")
    (run / "tex scan_dde.obj").symlink_to(victim)
    before = _tree(tmp_path)
    p = _cli(f"input={scans / 'tex scan.obj'}", f"output_dir={tmp_path / 'link' / '..' / 'link' / 'r'}", "save=obj",
             "report_html=true", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    after = _tree(tmp_path)
    changed = {q for q in after if before.get(q) != after[q]}
    assert changed and all(q.resolve().is_relative_to(run.resolve()) for q in changed), changed
    assert victim.read_text() == "do not touch\n"
    out = run / "tex scan_dde.obj"
    assert out.is_file() and not out.is_symlink() and (run / "tex.png").is_file()
    rep = json.loads((run / "report.json").read_text())
    assert rep["status"] == "ok" and rep["output"]["texture"]["written"] is True


def _square():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    return V, np.array([[0, 1, 2], [1, 3, 2]])


def _lib_calls():
    from dde.extrapolate import extend_border
    from dde.fill import fill_holes_in_chart
    from dde.optimize import minimize_mes
    from dde.parameterize import lscm

    V, F = _square()
    free = np.array([True, False, False, False])
    loop = np.array([0, 1, 3])
    nan = np.where(V == 1, np.nan, V)
    return {
        "lscm, negative index": (lambda: lscm(V, F - 3), "lscm: 5 face indices name no vertex"),
        "lscm, index too large": (lambda: lscm(V, F + 5), "lscm: 6 face indices name no vertex"),
        "lscm, NaN": (lambda: lscm(nan, F), "lscm: 3 vertices have NaN or Inf"),
        "fill, negative index": (lambda: fill_holes_in_chart(V, F - 3, [loop]), "fill_holes_in_chart: 5 face"),
        "fill, loop out of range": (lambda: fill_holes_in_chart(V, F, [np.array([0, 1, 9])]),
                                    "fill_holes_in_chart: a hole's loop names vertices that do not exist"),
        "fill, short loop": (lambda: fill_holes_in_chart(V, F, [np.array([0, 1])]), "at least 3 integer vertex"),
        "fill, UV rows": (lambda: fill_holes_in_chart(V, F, [loop], UV=np.zeros((3, 2))),
                          r"UV must be an \(4, 2\) array"),
        "fill, quads": (lambda: fill_holes_in_chart(V, np.array([[0, 1, 3, 2]]), [loop]), r"F must be an \(m, 3\)"),
        "minimize_mes, UV columns": (lambda: minimize_mes(V, V, F, free), r"minimize_mes: UV must be an \(4, 2\)"),
        "minimize_mes, index": (lambda: minimize_mes(V, V[:, :2], F + 1, free), "minimize_mes: 1 face indices"),
        "extend_border, index": (lambda: extend_border(V, F - 1, loop, distance=0.1), "extend_border: 1 face"),
        "extend_border, loop": (lambda: extend_border(V, F, np.array([0, 7, 3]), distance=0.1),
                                "extend_border: the border's loop names vertices that do not exist"),
    }


@pytest.mark.parametrize("case", sorted(_lib_calls()))
def test_the_library_entry_points_refuse_arrays_that_are_not_a_mesh(case):
    """Arrays in, arrays out, checked at the door (dde.topology.checked_mesh): libigl's LSCM
    crashed the process on a negative face index (a segmentation fault inside
    fill_holes_in_chart), an index too large was an IndexError from numpy.  Each is an
    InvalidMeshError naming the function and the problem."""
    from dde.errors import InvalidMeshError

    call, message = _lib_calls()[case]
    with pytest.raises(InvalidMeshError, match=message):
        call()
