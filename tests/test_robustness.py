"""Hostile inputs: a corpus generated here, each with its expected outcome.

Every case ends with a repaired mesh (status 0) or one line ``dde-pipeline: error:
<file>: <problem>`` with exit status 2; never a traceback, a hang or a silent bad
result.  The input file is untouched (same sha256) and a failed run leaves no mesh.
"""
from __future__ import annotations

import hashlib
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import DATA

TIMEOUT = 300


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-c", "from stages.cli import entry; entry()", *map(str, args)],
                          cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT)


def _ply(path: Path, V, F):
    lines = ["ply", "format ascii 1.0", f"element vertex {len(V)}", "property float x", "property float y",
             "property float z", f"element face {len(F)}", "property list uchar int vertex_indices", "end_header"]
    lines += [" ".join(repr(float(c)) if np.isfinite(c) else ("nan" if np.isnan(c) else ("inf" if c > 0 else "-inf"))
                       for c in v) for v in V]
    lines += ["3 " + " ".join(str(int(i)) for i in f) for f in F]
    path.write_text("\n".join(lines) + "\n")
    return path


def _grid(n=8):
    u, v = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    V = np.c_[u.ravel(), v.ravel(), np.zeros(n * n)].astype(float)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a, b = (i * n + j).ravel(), ((i + 1) * n + j).ravel()
    F = np.r_[np.c_[a, b, b + 1], np.c_[a, b + 1, a + 1]]
    return V, F


def _bunny():
    from stages.io import read_mesh
    return read_mesh(DATA / "bunny_5k_holes.ply")[:2]


def corpus(d: Path) -> dict:
    """name -> (path, expected): "error" (exit 2, one line naming the file) or "ok"."""
    cases = {}
    (d / "empty.ply").write_bytes(b"")
    cases["empty file"] = (d / "empty.ply", "error")
    V, F = _grid()
    p = _ply(d / "truncated.ply", V, F)
    p.write_text("\n".join(p.read_text().splitlines()[:30]) + "\n")  # the header announces more
    cases["truncated PLY"] = (p, "error")
    (d / "garbage.ply").write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    cases["binary garbage"] = (d / "garbage.ply", "error")
    Vn = V.copy()
    Vn[3] = [np.nan, 0, 0]
    Vn[5] = [np.inf, 1, 0]
    cases["NaN and Inf vertices"] = (_ply(d / "nan.ply", Vn, F), "error")
    Fo = F.copy()
    Fo[0] = [0, 1, len(V) + 7]
    cases["out-of-range index"] = (_ply(d / "oob.ply", V, Fo), "error")
    Fd = np.r_[F, F[:5], [[0, 0, 1], [2, 2, 2]]]  # duplicated faces, repeated indices
    cases["duplicated and degenerate faces"] = (_ply(d / "dup.ply", V, Fd), "ok")
    Vf = np.r_[V, [[3.5, 3.5, 2.0]]]
    e = F[10]
    cases["non-manifold fin"] = (_ply(d / "fin.ply", Vf, np.r_[F, [[e[0], e[1], len(V)]]]), "ok")
    cases["isolated vertices"] = (_ply(d / "isolated.ply", np.r_[V, [[50, 50, 50], [60, 60, 60]]], F), "ok")
    # a pinched vertex: two grids (a bowtie) whose only shared element is one corner vertex
    V6, F6 = _grid(6)
    V2 = V6 * [-1, -1, 1] + np.c_[np.zeros((len(V6), 2)), 0.3 * np.hypot(V6[:, 0], V6[:, 1])]
    second = np.r_[0, len(V6) + np.arange(len(V6) - 1)]  # vertex 0 is shared
    cases["pinched vertex"] = (_ply(d / "pinched.ply", np.r_[V6, V2[1:]], np.r_[F6, second[F6][:, ::-1]]), "ok")
    Vz = np.r_[V, [[0.5, 0.0, 0.0]]]
    cases["zero-area triangle"] = (_ply(d / "zero_area.ply", Vz, np.r_[F, [[0, len(V), 1]]]), "ok")
    Fflip = F.copy()
    Fflip[::7] = Fflip[::7, ::-1]
    cases["flipped patches"] = (_ply(d / "flipped.ply", V, Fflip), "ok")
    cases["one triangle"] = (_ply(d / "one.ply", np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]), [[0, 1, 2]]),
                             "ok")  # kept: cleanup never removes the last component
    Vb, Fb = _bunny()
    cases["large scale (1e9)"] = (_ply(d / "big.ply", Vb * 1e9 / np.ptp(Vb), Fb), "ok")
    cases["small scale (1e-9)"] = (_ply(d / "small.ply", Vb * 1e-9 / np.ptp(Vb), Fb), "ok")
    # two holes that share a vertex: remove two faces that touch at one vertex of a grid
    Vg, Fg = _grid(10)
    cen = Vg[Fg].mean(axis=1)
    drop = (np.linalg.norm(cen - [4.33, 4.66, 0], axis=1) < 0.4) | (np.linalg.norm(cen - [4.66, 5.33, 0], axis=1) < 0.4)
    cases["two holes sharing a vertex"] = (_ply(d / "shared_vertex.ply", Vg, Fg[~drop]), "ok")
    # quads and a pentagon in OBJ
    obj = ["v 0 0 0", "v 1 0 0", "v 1 1 0", "v 0 1 0", "v 2 0 0", "v 2 1 0", "v 1.5 2 0",
           "f 1 2 3 4", "f 2 5 6 3", "f 3 6 7 4"]
    (d / "quads.obj").write_text("\n".join(obj) + "\n")
    cases["quads and polygons in OBJ"] = (d / "quads.obj", "ok")
    obj2 = ["mtllib missing.mtl", "v 0 0 0", "v 1 0 0", "v 0 1 0", "v 1 1 0", "vt 0 0", "vt 1 0", "vt 0 1",
            "vt 1 1", "usemtl nothing", "f 1/1 2/2 3/3", "f 3/3 2/2 4/4"]
    (d / "no_mtl.obj").write_text("\n".join(obj2) + "\n")
    cases["OBJ whose MTL is missing"] = (d / "no_mtl.obj", "ok")
    sub = d / "dossier ÿ été"
    sub.mkdir()
    cases["non-ASCII path with spaces"] = (_ply(sub / "scan ünïcode.ply", *_bunny()), "ok")
    # two sheets that cross each other (self-intersecting input)
    Va, Fa = _grid(8)
    Vb2 = Va[:, [0, 2, 1]] + [0.0, 3.5, -3.5]
    cases["self-intersecting input"] = (_ply(d / "crossing.ply", np.r_[Va, Vb2], np.r_[Fa, Fa + len(Va)]), "ok")
    # a hole as large as the mesh: a thin ring of faces around a big opening
    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    ring = np.r_[np.c_[np.cos(t), np.sin(t), np.zeros(64)], np.c_[1.05 * np.cos(t), 1.05 * np.sin(t), np.zeros(64)]]
    k = np.arange(64)
    Fr = np.r_[np.c_[k, (k + 1) % 64, 64 + k], np.c_[(k + 1) % 64, 64 + (k + 1) % 64, 64 + k]]
    cases["a hole as large as the mesh"] = (_ply(d / "big_hole.ply", ring, Fr), "ok")
    (d / "tex.mtl").write_text("newmtl m\nKd 1 1 1\nmap_Kd no_such_image.png\n")
    obj3 = ["mtllib tex.mtl"] + [f"v {x} {y} {z}" for x, y, z in Vb[:200]] + ["vt 0 0", "vt 1 0", "vt 0 1"]
    obj3 += ["usemtl m"] + [f"f {a + 1}/1 {b + 1}/2 {c + 1}/3" for a, b, c in Fb[np.all(Fb < 200, axis=1)]]
    (d / "missing_image.obj").write_text("\n".join(obj3) + "\n")
    cases["OBJ whose texture image is missing"] = (d / "missing_image.obj", "ok")
    (d / "mesh.xyz").write_text("0 0 0\n")
    cases["unsupported extension"] = (d / "mesh.xyz", "error")
    cases["missing file"] = (d / "nothing_here.ply", "error")
    return cases


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("corpus")
    out = {}
    for name, (path, expected) in corpus(d).items():  # one CLI run per case
        before = hashlib.sha256(path.read_bytes()).hexdigest() if path.exists() else None
        run_dir = d / "runs" / name.replace(" ", "_")
        t0 = time.perf_counter()
        p = _cli(f"input={path}", f"output_dir={run_dir}", "report_html=false", cwd=d)
        after = hashlib.sha256(path.read_bytes()).hexdigest() if path.exists() else None
        out[name] = (p, expected, before, after, run_dir, time.perf_counter() - t0, path)
    return out


CASES = ["empty file", "truncated PLY", "binary garbage", "NaN and Inf vertices", "out-of-range index",
         "duplicated and degenerate faces", "non-manifold fin", "isolated vertices", "pinched vertex",
         "zero-area triangle",
         "flipped patches", "one triangle", "large scale (1e9)", "small scale (1e-9)", "two holes sharing a vertex",
         "quads and polygons in OBJ", "OBJ whose MTL is missing", "non-ASCII path with spaces",
         "self-intersecting input", "a hole as large as the mesh", "OBJ whose texture image is missing",
         "unsupported extension", "missing file"]


def _counts(rep):
    return rep["cleanup"]["counts"]


def _filled(rep):
    return [h["filled"] for h in rep["holes"]]


# the documented repair of every case that ends with a mesh: what the report must show
REPAIRS = {
    "duplicated and degenerate faces": lambda r: _counts(r)["duplicated_triangles"]["faces_removed"] == 5
    and _counts(r)["degenerate_triangles"]["faces_removed"] == 2,
    "non-manifold fin": lambda r: _counts(r)["non_manifold_edges"]["faces_removed"] == 1,
    "isolated vertices": lambda r: _counts(r)["unreferenced_vertices"]["vertices_removed"] == 2,
    # kept as it is: a pinched vertex is edge-manifold (the charts split it); both borders stay open
    "pinched vertex": lambda r: r["output"]["faces"] == 100 and r["output"]["boundary_loops"] == 2,
    "zero-area triangle": lambda r: r["output"]["faces"] == 99,  # kept: cleanup removes repeated indices only
    # one consistent orientation: the 14 flipped faces, or the 84 others
    "flipped patches": lambda r: _counts(r)["orientation"]["faces_flipped"] in (14, 84),
    "one triangle": lambda r: r["output"]["faces"] == 1,
    "large scale (1e9)": lambda r: _filled(r) == [True] * 5 and r["output"]["boundary_loops"] == 0,
    "small scale (1e-9)": lambda r: _filled(r) == [True] * 5 and r["output"]["boundary_loops"] == 0,
    # one loop through the shared vertex, filled; the grid's outer border stays open
    "two holes sharing a vertex": lambda r: _filled(r) == [True] and r["output"]["boundary_loops"] == 1,
    "quads and polygons in OBJ": lambda r: r["output"]["faces"] == 6,  # three quads, fan-triangulated
    "OBJ whose MTL is missing": lambda r: r["output"]["faces"] == 2,
    "non-ASCII path with spaces": lambda r: _filled(r) == [True] * 5,
    "self-intersecting input": lambda r: r["output"]["boundary_loops"] == 2,  # two open sheets, kept
    # both loops of the ring are borders (left open), none is a hole to fill
    "a hole as large as the mesh": lambda r: r["holes"] == [] and r["output"]["boundary_loops"] == 2,
    "OBJ whose texture image is missing": lambda r: r["output"]["faces"] > 0,
}


@pytest.mark.parametrize("name", CASES)
def test_hostile_input(runs, name):
    p, expected, before, after, run_dir, seconds, path = runs[name]
    assert "Traceback" not in p.stderr and "internal error" not in p.stderr, p.stderr[-2000:]
    assert before == after  # the input is never touched
    if expected == "error":
        assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
        err = [l for l in p.stderr.splitlines() if l.startswith("dde-pipeline: error:")]
        assert len(err) == 1 and path.name in err[0], p.stderr
        assert not list(run_dir.glob("*_dde.*")) if run_dir.exists() else True  # no partial output
        if (run_dir / "report.json").exists():
            assert json.loads((run_dir / "report.json").read_text())["status"] == "failed"
    else:
        assert p.returncode == 0, (p.stdout, p.stderr)
        rep = json.loads((run_dir / "report.json").read_text())
        assert rep["status"] == "ok" and rep["output"]["edge_manifold"] is True
        assert REPAIRS[name](rep), {k: rep.get(k) for k in ("cleanup", "holes", "output")}
        from stages.io import read_mesh
        V, F, _, _ = read_mesh(rep["output"]["path"])
        assert np.all(np.isfinite(V)) and F.shape[0] > 0
    assert not list(run_dir.glob(".*.tmp*")) if run_dir.exists() else True  # no temporary file left


def test_a_job_killed_mid_run_leaves_no_partial_output_and_is_redone_on_resume(tmp_path):
    """SIGKILL a sweep while it runs; the run directories hold whole files or none, and
    resume redoes only what did not finish."""
    import shutil
    folder = tmp_path / "scans"
    folder.mkdir()
    for i in range(4):
        shutil.copy(DATA / "bunny_5k_holes.ply", folder / f"{i}.ply")
    sweep = tmp_path / "sw"
    args = [sys.executable, "-c", "from stages.cli import entry; entry()", "-m", "dataset=folder",
            f"dataset.path={folder}", f"hydra.sweep.dir={sweep}"]
    proc = subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not list(sweep.glob("*/report.json")):  # until the first job is done
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    from stages.io import read_mesh
    done = []
    for d in sweep.glob("*_*"):
        if not d.is_dir():
            continue
        assert not list(d.glob(".*")) or all(x.name == ".hydra" for x in d.glob(".*"))  # no temporary files
        mesh = list(d.glob("*_dde.ply"))
        if mesh:
            read_mesh(mesh[0])  # whole, readable
        rep = d / "report.json"
        if rep.exists() and json.loads(rep.read_text()).get("status") == "ok":
            done.append(d.name)
    assert 1 <= len(done) < 4
    p = subprocess.run(args + ["resume=true"], cwd=tmp_path, capture_output=True, text=True, timeout=TIMEOUT)
    assert p.returncode == 0, p.stdout + p.stderr
    assert f"{4 - len(done)} ok, 0 failed, {len(done)} skipped" in p.stdout


def _disc_with_hole(bend: float, centre):
    """A bent unit disc with a round hole of radius 0.3 at ``centre``: (V, F, the hole's loop)."""
    from conftest import disc
    from dde.topology import boundary_loops
    UV, F = disc(1.0, 0.01)
    V = np.c_[UV, bend * UV[:, 0] ** 2]
    F = F[np.linalg.norm(V[F].mean(axis=1)[:, :2] - np.asarray(centre), axis=1) > 0.3]
    used = np.unique(F)
    remap = np.full(len(V), -1)
    remap[used] = np.arange(used.size)
    V, F = V[used], remap[F]
    return V, F, [L.vertices for L in boundary_loops(F, len(V))][1]


def test_time_budget_reports_the_holes_left(tmp_path):
    from stages.pipeline import run_pipeline
    from conftest import compose
    rep = run_pipeline(compose([f"input={DATA / 'bunny_5k_holes.ply'}", "fill.time_budget_s=0",
                                "charts=per_hole", "report_html=false"]), tmp_path / "r")
    assert rep["status"] == "ok"
    left = [h for h in rep["holes"] if not h["filled"]]
    assert left and all("time budget" in h["reason"] for h in left)


def test_newton_failure_falls_back_to_sqp(monkeypatch):
    """The numerical guard: a hole whose Newton minimization fails is filled with SQP."""
    import dde.optimize as opt
    from dde.errors import OptimizationError
    from dde.fill import FillOptions, fill_holes_in_chart
    V, F, hole = _disc_with_hole(0.1, (0.0, 0.0))
    real = opt._newton

    def broken(*a, **k):
        raise OptimizationError("injected failure")
    monkeypatch.setattr(opt, "_newton", broken)
    _, (r,) = fill_holes_in_chart(V, F, [hole], options=FillOptions(method="newton", skinny_max_rounds=0))
    monkeypatch.setattr(opt, "_newton", real)
    assert r.optimizer.method == "sqp" and "sqp after newton failed" in r.fallback


def test_file_names_are_data_not_code(tmp_path):
    """A mesh whose name looks like an interpolation is read under its own name, and its
    outputs stay in the sweep folder."""
    import shutil
    folder = tmp_path / "scans"
    folder.mkdir()
    odd = folder / "scan_${oc.env:HOME}.ply"
    shutil.copy(DATA / "bunny_5k_holes.ply", odd)
    sweep = tmp_path / "sw"
    p = _cli("-m", "dataset=folder", f"dataset.path={folder}", f"hydra.sweep.dir={sweep}", "report_html=false",
             cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    rep = json.loads(next(sweep.glob("*/report.json")).read_text())
    assert rep["input"]["path"] == str(odd)
    assert Path(rep["output"]["path"]).resolve().is_relative_to(sweep.resolve())


ODD_NAMES = ["back\\slash.ply", "trailing\\", "two\\\\back.ply", "o'neil.ply", "o\\'neil.ply", 'quote"d.ply',
             "scan, part 1.ply", "scan=2.ply", "a$b.ply", "brace{x}.ply", "${oc.env:HOME}.ply",
             "\\${oc.env:HOME}.ply", "\\\\${x}.ply", "semi;colon.ply", "star*.ply", "ünïcode 東京.ply"]


@pytest.mark.parametrize("name", ODD_NAMES)
def test_a_quoted_path_reads_back_as_the_same_path(name):
    """The sweep's ``input=`` values (``stages.cli._quote``) go through Hydra's override
    grammar, then OmegaConf: every file name comes out as it is.  A backslash that
    precedes no quote is literal to Hydra, and was doubled, so ``back\\slash.ply`` in a
    folder was reported as "no such file"."""
    from conftest import compose
    from stages.cli import _quote

    path = f"/data/scans/{name}"
    assert compose([f"input={_quote(path)}"]).input == path


def test_slim_is_the_last_parameterization_of_a_hole_fill(monkeypatch):
    """The fallback order of a hole fill: LSCM, a planar projection, Tutte, then Tutte
    refined by SLIM; with the first three made to fail, SLIM fills the hole."""
    import dde.fill as fill
    from dde.errors import ParameterizationError
    V, F, hole = _disc_with_hole(0.2, (0.2, 0.0))
    real = fill._fill_in_uv

    def only_slim(*a, kind, **k):
        if kind != "slim":
            raise ParameterizationError(f"{kind} made to fail")
        return real(*a, kind=kind, **k)
    monkeypatch.setattr(fill, "_fill_in_uv", only_slim)
    _, (r,) = fill.fill_holes_in_chart(V, F, [hole], options=fill.FillOptions(skinny_max_rounds=0))
    assert isinstance(r, fill.HoleFill) and r.parameterization == "slim"
    assert np.all(np.isfinite(r.points)) and r.points.shape[0] > 10


def test_folded_edges_counts_the_flipped_triangles_only():
    """The post-solve check: a flat grid has no fold; a vertex pushed across its
    neighbours in the plane flips its triangles (normals opposite)."""
    from conftest import grid
    from dde.fill import folded_edges
    UV, F = grid(5, 5)
    X = np.c_[UV, np.zeros(len(UV))]
    assert folded_edges(X, F, 0) == 0
    Xf = X.copy()
    Xf[12, :2] += [2.6, 0.0]  # the centre vertex thrown past its right-hand ring
    assert folded_edges(Xf, F, 0) > 0
    assert folded_edges(Xf, F, len(F)) == 0  # no new face: old folds are not the fill's
    Xn = X.copy()
    Xn[12] = np.nan
    assert folded_edges(Xn, F, 0) > 0  # non-finite counts as folded
    # an old fin at the rim: old face A is folded against old face B; new face C folds
    # against A too, which is the input's fold, not the fill's
    P = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.2, 0.1], [0.3, 0.3, 0.1]], float)
    T = np.array([[0, 1, 2], [1, 0, 3], [2, 1, 4]])  # A, B, C
    assert folded_edges(P, T, 2) == 0
    assert folded_edges(P, T, 1) == 2  # with B new as well, both folds are the fill's


def test_a_folded_newton_result_is_retried_with_sqp_then_a_typed_failure(monkeypatch):
    """After every solve the result is checked for folds (flipped triangles): a fold is an
    OptimizationError, so Newton's result is replaced by SQP's; when SQP folds too, the
    hole fails with a typed reason and the others are still filled."""
    import dde.fill as fill
    V, F, hole = _disc_with_hole(0.1, (0.0, 0.0))
    real = fill.minimize_mes
    folding = {"newton"}

    def folds(X0, UV, Fl, free, **kw):
        r = real(X0, UV, Fl, free, **kw)
        if kw.get("method") in folding:
            k = np.nonzero(np.asarray(free))[0][0]
            r.X[k] = r.X[k] + 50.0 * (r.X[k] - X0[~np.asarray(free)].mean(axis=0))  # thrown far out
        return r
    monkeypatch.setattr(fill, "minimize_mes", folds)
    opts = fill.FillOptions(method="newton", skinny_max_rounds=0)
    _, (r,) = fill.fill_holes_in_chart(V, F, [hole], options=opts)
    assert isinstance(r, fill.HoleFill) and r.optimizer.method == "sqp" and "folds over" in r.fallback
    folding.add("sqp")
    import dataclasses
    _, (r,) = fill.fill_holes_in_chart(V, F, [hole], options=dataclasses.replace(opts, last_resort="none"))
    assert isinstance(r, fill.HoleFailure) and r.reason.startswith("OptimizationError") and "folds over" in r.reason
    # with the default last resort the hole is closed by the outline's min-dihedral
    # triangulation (no new vertex, nothing optimized), and the fill says why
    _, (r,) = fill.fill_holes_in_chart(V, F, [hole], options=opts)
    assert isinstance(r, fill.HoleFill) and r.parameterization == "dihedral_patch" and r.points.shape == (0, 3)
    assert "folds over" in r.fallback and r.faces.shape == (hole.size - 2, 3)


def test_a_folded_first_minimum_fails_the_attempt_before_step_6(monkeypatch):
    """The fold guard runs on the first minimum too: a Newton result that folds is
    refused before paper step 6 and its re-minimization, so step 6 runs once, for the
    SQP retry that does not fold."""
    import dde.fill as fill
    V, F, hole = _disc_with_hole(0.1, (0.0, 0.0))
    real_min, real_skinny = fill.minimize_mes, fill.remove_skinny_triangles
    step6 = []

    def folds(X0, UV, Fl, free, **kw):
        r = real_min(X0, UV, Fl, free, **kw)
        if kw.get("method") == "newton":
            k = np.nonzero(np.asarray(free))[0][0]
            r.X[k] = r.X[k] + 50.0 * (r.X[k] - X0[~np.asarray(free)].mean(axis=0))
        return r

    def skinny(*a, **kw):
        step6.append(a[3].shape[0])  # the new vertices it starts from
        return real_skinny(*a, **kw)
    monkeypatch.setattr(fill, "minimize_mes", folds)
    monkeypatch.setattr(fill, "remove_skinny_triangles", skinny)
    _, (r,) = fill.fill_holes_in_chart(V, F, [hole], options=fill.FillOptions(method="newton"))
    assert isinstance(r, fill.HoleFill) and r.optimizer.method == "sqp" and "folds over" in r.fallback
    assert len(step6) == 1 and r.skinny is not None
    Fo = np.vstack([F, r.faces])
    from dde.topology import boundary_loops, edge_face_counts
    ec = edge_face_counts(Fo)
    assert ec["non_manifold_edges"] == 0 and ec["misoriented_edges"] == 0
    assert len(boundary_loops(Fo, V.shape[0])) == len(boundary_loops(F, V.shape[0])) - 1  # the hole is closed


def test_a_fold_in_the_capped_lscm_goes_on_to_the_next_parameterization(monkeypatch):
    """A fold (OptimizationError) in the capped-LSCM attempt is retried with SQP, then the
    next parameterization (the planar projection) is tried: it does not end the hole's
    fill with the capped attempt's error."""
    import dde.fill as fill
    from dde.errors import OptimizationError, TriangulationError
    V, F, hole = _disc_with_hole(0.1, (0.0, 0.0))
    real = fill._fill_in_uv
    tried = []

    def fake(*a, kind, **k):
        tried.append((kind, a[7].method))
        if kind == "lscm":
            raise TriangulationError("made to fail")
        if kind == "lscm_capped":
            raise OptimizationError("the minimized surface folds over 3 edges (made to)")
        return real(*a, kind=kind, **k)
    monkeypatch.setattr(fill, "_fill_in_uv", fake)
    opts = fill.FillOptions(method="newton", skinny_max_rounds=0)
    _, (r,) = fill.fill_holes_in_chart(V, F, [hole], options=opts)
    assert isinstance(r, fill.HoleFill) and r.parameterization == "projection"
    assert ("lscm_capped", "newton") in tried and ("lscm_capped", "sqp") in tried


def test_the_retry_order_of_a_hole_that_fails_in_its_chart(monkeypatch):
    """The documented order: the hole's chart (LSCM), then smaller per-hole charts
    (``charts.retry_per_hole``), then the per-hole chart again with the flip-free
    fallback parameterizations (planar projection, Tutte, SLIM); SQP replaces Newton
    within each attempt (above)."""
    import stages.dde as sd
    from stages.pipeline import repair_arrays
    from conftest import compose
    import dde.fill as fill
    from dde.errors import ParameterizationError
    V, F, _ = _disc_with_hole(0.1, (0.2, 0.0))
    calls = []
    real, real_uv = sd.fill_holes_in_chart, fill._fill_in_uv

    def recorded(Vc, Fc, holes, *, options, **kw):
        calls.append(options.projection_fallback)
        return real(Vc, Fc, holes, options=options, **kw)

    def lscm_fails(*a, kind, **k):  # every LSCM attempt fails
        if kind.startswith("lscm"):
            raise ParameterizationError("LSCM made to fail")
        return real_uv(*a, kind=kind, **k)
    monkeypatch.setattr(sd, "fill_holes_in_chart", recorded)
    monkeypatch.setattr(fill, "_fill_in_uv", lscm_fails)
    st, rep = repair_arrays(V, F, compose(["input=x.ply", "charts=global", "report_html=false"]))
    strategies = [(c["strategy"], c["ring_width_edges"]) for c in rep["charts"]]
    assert strategies[0] == ("global", None)
    widths = [w for s, w in strategies[1:-1]]
    assert all(s == "per_hole" for s, _ in strategies[1:]) and widths == sorted(widths, reverse=True)
    assert calls == [False] * (len(strategies) - 1) + [True]
    (h,) = rep["holes"]
    assert h["filled"] and h["parameterization"] in ("projection", "tutte", "slim")


def test_a_real_scan_damaged_every_way_at_once_ends_repaired(tmp_path):
    """A real range scan (bunny_zipper_res2: 150 non-manifold edges of its own) with more
    damage: duplicated faces, fins on 20 edges, 40 stray one-triangle components, a small
    sheet pinched to it at one vertex, and its vertices shuffled.  The run ends with an
    edge-manifold, finite mesh; the cleanup report accounts for the damage."""
    from conftest import compose, shared
    from stages.io import read_mesh
    from stages.pipeline import run_pipeline
    V, F = read_mesh(shared("bunny_zipper_res2.ply"))[:2]
    rng = np.random.default_rng(7)
    n, diag = len(V), float(np.linalg.norm(np.ptp(V, axis=0)))
    fins = F[rng.choice(len(F), 20, replace=False)]
    tips = V[fins[:, :2]].mean(axis=1) + 0.02 * diag * rng.standard_normal((20, 3))
    Ff = np.c_[fins[:, 0], fins[:, 1], n + np.arange(20)]
    stray_c = V.min(0) - 0.5 * diag + diag * rng.random((40, 3))
    stray_v = (stray_c[:, None, :] + 0.002 * diag * rng.standard_normal((40, 3, 3))).reshape(-1, 3)
    Fs = n + 20 + np.arange(120).reshape(40, 3)
    Vg, Fg = _grid(5)
    Vg = V[0] + 0.005 * diag * Vg[:, [0, 2, 1]]
    gid = np.r_[0, n + 140 + np.arange(len(Vg) - 1)]  # its corner is the scan's vertex 0
    V2 = np.r_[V, tips, stray_v, Vg[1:]]
    F2 = np.r_[F, F[:60], Ff, Fs, gid[Fg]]
    perm = rng.permutation(len(V2))
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    path = _ply(tmp_path / "damaged res2.ply", V2[perm], inv[F2])
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    rep = run_pipeline(compose([f"input={path}", "report_html=false"]), tmp_path / "run")
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before
    assert rep["status"] == "ok" and rep["output"]["edge_manifold"] is True
    c = rep["cleanup"]["counts"]
    assert c["duplicated_triangles"]["faces_removed"] >= 60 and c["non_manifold_edges"]["faces_removed"] >= 20
    assert c["tiny_components"]["faces_removed"] >= 40
    Vo, Fo = read_mesh(rep["output"]["path"])[:2]
    assert np.all(np.isfinite(Vo))
    assert all(h["filled"] or h["reason"] for h in rep["holes"]) and sum(h["filled"] for h in rep["holes"]) >= 5
def test_patch_lscm_is_the_conformal_map_of_a_planar_ring():
    """On a flat disc with a hole, the LSCM of the first ring plus a patch triangulated in
    Tutte's (non-conformal) map is a similarity of the plane: the oracle is the
    vertices' own x, y; the map is NaN off the first ring, whose faces are positive."""
    import dde.fill as fill
    from dde.parameterize import signed_areas
    from dde.triangulate import polygon_signed_area
    V, F, hole = _disc_with_hole(0.0, (0.2, 0.0))
    UVt = fill.tutte_disc_map(V, F, hole)
    UV, ring = fill.patch_lscm(V, F, UVt, hole, np.arange(len(V)), fill.edge_keys(F), fill.FillOptions())
    on = np.isfinite(UV).all(axis=1)
    assert np.array_equal(on, np.isin(np.arange(len(V)), F[ring]))
    z, w = V[on, 0] + 1j * V[on, 1], UV[on, 0] + 1j * UV[on, 1]
    A = np.c_[z, np.ones_like(z)]
    coef = np.linalg.lstsq(A, w, rcond=None)[0]  # w = a z + b, a similarity
    assert np.max(np.abs(A @ coef - w)) < 1e-8 * np.max(np.abs(w))
    assert np.all(signed_areas(UV, F[ring]) > 0) and polygon_signed_area(UV[hole]) < 0


def test_lscm_with_a_fold_far_from_the_hole_still_fills_it(monkeypatch):
    """A chart LSCM that flips faces away from a hole (mocked: faces far from it mirrored
    in place) is the first fallback for the hole, whose own rings are flip-free."""
    import dde.fill as fill
    V, F, hole = _disc_with_hole(0.3, (0.2, 0.0))
    real = fill.lscm

    def folded(V_, F_, **kw):
        UV = real(V_, F_, **kw)
        far = np.nonzero(np.linalg.norm(V_[:, :2] - [-0.8, 0.0], axis=1) < 0.1)[0]
        UV[far, 1] = -UV[far, 1] + 2 * UV[far, 1].mean()  # fold a patch at the far side
        return UV
    monkeypatch.setattr(fill, "lscm", folded)
    _, (r,) = fill.fill_holes_in_chart(V, F, [hole], options=fill.FillOptions(skinny_max_rounds=0,
                                                                               projection_fallback=False))
    assert isinstance(r, fill.HoleFailure)  # without fallbacks the flipped LSCM is refused, as before
    _, (r,) = fill.fill_holes_in_chart(V, F, [hole], options=fill.FillOptions(skinny_max_rounds=0))
    assert isinstance(r, fill.HoleFill) and r.parameterization == "lscm_local"
    assert np.all(np.isfinite(r.points)) and r.points.shape[0] > 10


def test_when_every_attempt_and_the_dihedral_patch_fail_a_centroid_fan_closes_the_hole(monkeypatch):
    """The last resort's second half (dde/fill.py:centroid_fan_fill): every DDE fill of
    the hole fails and so does its min-dihedral patch (as for a 4-edge pocket whose two
    diagonals are edges of the mesh already); a fan around one new vertex at the outline's
    centroid closes it, oriented with the chart, and the fill says why.  A fan that would
    cross the surface is refused and the hole stays open with every reason."""
    import dde.fill as fill
    from dde.errors import TriangulationError
    from dde.topology import boundary_loops, edge_face_counts
    V, F, hole = _disc_with_hole(0.1, (0.0, 0.0))

    def fails(*a, **kw):
        raise TriangulationError("forced failure (test)")
    monkeypatch.setattr(fill, "_solve_in", fails)
    monkeypatch.setattr(fill, "dihedral_patch_fill", fails)
    _, (r,) = fill.fill_holes_in_chart(V, F, [hole], options=fill.FillOptions(skinny_max_rounds=0))
    assert isinstance(r, fill.HoleFill) and r.parameterization == "centroid_fan"
    assert np.allclose(r.points, V[hole].mean(axis=0)[None]) and r.faces.shape == (hole.size, 3)
    assert "forced failure" in r.fallback and "centroid" in r.fallback
    Fo = np.vstack([F, r.faces])
    Vo = np.vstack([V, r.points])
    ec = edge_face_counts(Fo)
    assert ec["non_manifold_edges"] == 0 and ec["misoriented_edges"] == 0
    assert len(boundary_loops(Fo, Vo.shape[0])) == len(boundary_loops(F, V.shape[0])) - 1
    # a flap of surface through the hole at the centroid's height: the fan would cross it, refused
    centre = V[hole].mean(axis=0)
    flap = np.array([[-2.0, -2.0, centre[2] - 1e-3], [2.0, -2.0, centre[2] - 1e-3], [0.0, 2.5, centre[2] + 1e-3]])
    V2 = np.vstack([V, flap])
    F2 = np.vstack([F, [[V.shape[0], V.shape[0] + 1, V.shape[0] + 2]]])
    _, (r2,) = fill.fill_holes_in_chart(V2, F2, [hole], options=fill.FillOptions(skinny_max_rounds=0))
    assert isinstance(r2, fill.HoleFailure) and "a fan around the outline's centroid: it would cross" in r2.reason


def test_a_sliver_hole_is_closed_by_the_last_resort_under_its_own_angle_guard():
    """A crack the scanner missed at a grazing angle: a 3-edge hole with a 0.35° corner.
    Every DDE attempt is refused by min_new_angle_deg (0.5°); the min-dihedral patch, the
    only triangle there is, passes the last resorts' own guard (last_resort_min_angle_deg,
    0.05°) and closes it; with that guard at 1° the hole stays open with every reason."""
    import triangle

    import dde.fill as fill
    from dde.metrics import triangle_min_angles
    from dde.topology import boundary_loops
    sq = np.array([[-1, -1], [2, -1], [2, 1], [-1, 1]], float)
    sl = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.003]])
    seg = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 4]])
    t = triangle.triangulate({"vertices": np.vstack([sq, sl]), "segments": seg, "holes": [sl.mean(0)]}, "pYq25a0.05Q")
    P, F = t["vertices"], t["triangles"].astype(np.int64)
    V = np.c_[P, 0.1 * P[:, 1]]
    hole = min(boundary_loops(F, len(V)), key=lambda L: len(L.vertices)).vertices
    assert hole.size == 3 and 0.3 < triangle_min_angles(V, [hole])[0] < 0.4
    _, (r,) = fill.fill_holes_in_chart(V, F, [hole])
    assert isinstance(r, fill.HoleFill) and r.parameterization == "dihedral_patch"
    assert r.points.shape == (0, 3) and sorted(r.faces[0]) == sorted(hole)
    assert "min_new_angle_deg=0.5" in r.fallback
    _, (r,) = fill.fill_holes_in_chart(V, F, [hole], options=fill.FillOptions(last_resort_min_angle_deg=1.0))
    assert isinstance(r, fill.HoleFailure) and "last_resort_min_angle_deg=1.0" in r.reason
