"""The dde-pipeline command: errors on bad input are one line, typed, exit status 2."""
import subprocess
import sys
from pathlib import Path

import numpy as np

from conftest import ROOT

CLI = [sys.executable, "-m", "stages.cli"]


def cli(*args, cwd=ROOT):
    return subprocess.run(CLI + list(args), cwd=cwd, capture_output=True, text=True, timeout=300)


def _one_line_error(p, needle):
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    err = [l for l in p.stderr.splitlines() if l.strip()]
    assert len(err) == 1, p.stderr
    assert err[0].startswith("dde-pipeline: error: ")
    assert needle in err[0], err[0]
    assert "Traceback" not in p.stderr


def write_ply(path: Path, V, F):
    lines = ["ply", "format ascii 1.0", f"element vertex {len(V)}", "property float x", "property float y",
             "property float z", f"element face {len(F)}", "property list uchar int vertex_indices", "end_header"]
    lines += [" ".join(str(x) for x in v) for v in V]
    lines += ["3 " + " ".join(str(int(i)) for i in f) for f in F]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_cli_repairs_demo_scan(tmp_path, demo_scan):
    p = cli(f"input={demo_scan}", f"output_dir={tmp_path}")
    assert p.returncode == 0, p.stderr
    assert "repaired mesh:" in p.stdout and (tmp_path / "bunny_5k_holes_dde.ply").exists()
    assert (tmp_path / "report.json").exists() and (tmp_path / ".hydra" / "config.yaml").exists()


def test_missing_file(tmp_path):
    _one_line_error(cli(f"input={tmp_path / 'nope.ply'}", f"output_dir={tmp_path / 'o'}"), "no such file")


def test_unsupported_extension(tmp_path):
    f = tmp_path / "mesh.xyz"
    f.write_text("1 2 3\n")
    _one_line_error(cli(f"input={f}", f"output_dir={tmp_path / 'o'}"), "unsupported extension")


def test_empty_file(tmp_path):
    f = tmp_path / "empty.ply"
    f.write_bytes(b"")
    _one_line_error(cli(f"input={f}", f"output_dir={tmp_path / 'o'}"), "empty")


def test_mesh_without_faces(tmp_path):
    f = write_ply(tmp_path / "points.ply", np.random.default_rng(0).random((10, 3)), [])
    _one_line_error(cli(f"input={f}", f"output_dir={tmp_path / 'o'}"), "no faces")


def test_nan_coordinates(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.nan, 1, 1]])
    f = write_ply(tmp_path / "nan.ply", V, [[0, 1, 2], [1, 3, 2]])
    _one_line_error(cli(f"input={f}", f"output_dir={tmp_path / 'o'}"), "NaN or Inf")


def test_inf_coordinates(tmp_path):
    f = tmp_path / "inf.obj"
    f.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1e999 1 1\nf 1 2 3\nf 2 4 3\n")
    _one_line_error(cli(f"input={f}", f"output_dir={tmp_path / 'o'}"), "NaN or Inf")


def test_unparsable_ascii_ply(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.inf, 1, 1]])  # RPly cannot read "inf"
    f = write_ply(tmp_path / "inf.ply", V, [[0, 1, 2], [1, 3, 2]])
    _one_line_error(cli(f"input={f}", f"output_dir={tmp_path / 'o'}"), "cannot parse")


def test_out_of_range_indices(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    f = tmp_path / "oob.obj"
    f.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n")
    p = cli(f"input={f}", f"output_dir={tmp_path / 'o'}")
    # Open3D drops faces with out-of-range OBJ indices while reading; either way no crash
    assert p.returncode in (0, 2), p.stderr
    assert "Traceback" not in p.stderr
    f2 = write_ply(tmp_path / "oob.ply", V, [[0, 1, 2], [0, 1, 7]])
    p2 = cli(f"input={f2}", f"output_dir={tmp_path / 'o2'}")
    _one_line_error(p2, "out of range")


def test_missing_input_argument(tmp_path):
    _one_line_error(cli(f"output_dir={tmp_path}"), "no input mesh given")


def test_debug_shows_traceback(tmp_path):
    p = cli(f"input={tmp_path / 'nope.ply'}", f"output_dir={tmp_path / 'o'}", "debug=true")
    assert p.returncode == 2 and "Traceback" in p.stderr


def test_failed_run_writes_failed_report_and_no_mesh(tmp_path):
    import json
    cli(f"input={tmp_path / 'nope.ply'}", f"output_dir={tmp_path / 'o'}")
    rep = json.loads((tmp_path / "o" / "report.json").read_text())
    assert rep["status"] == "failed" and rep["error"]["type"] == "MeshFileNotFoundError"
    assert not list((tmp_path / "o").glob("*.ply"))


def test_blend_placement_file_missing_is_one_line(tmp_path, demo_scan):
    p = cli(f"input={demo_scan}", "blend=manual", f"blend.placement_file={tmp_path / 'nope.json'}",
            f"output_dir={tmp_path / 'out'}")
    _one_line_error(p, "nope.json")


def test_a_multirun_over_a_list_of_inputs_runs_one_job_per_file_and_names_each(tmp_path):
    """``-m input=a.ply,b.ply`` is Hydra's sweep syntax; the CLI quoted the whole list as one
    path and ran one job on a file that does not exist.  Each path is its own job now, a
    file whose own name has a comma stays whole, and a missing one fails alone, named in
    the summary (a run that fails before its mesh is read still records its input)."""
    import json
    import shutil
    from conftest import DATA

    a = tmp_path / "scan, part 1.ply"
    b = tmp_path / "b.ply"
    for p in (a, b):
        shutil.copy(DATA / "bunny_5k_holes.ply", p)
    missing = tmp_path / "missing.ply"
    sweep = tmp_path / "sw"
    p = cli("-m", f"input={a},{missing},{b}", f"hydra.sweep.dir={sweep}", "report_html=false",
            "metrics.distance_to_input=false")
    reports = sorted(sweep.glob("*/report.json"))
    assert len(reports) == 3, p.stdout + p.stderr
    got = {Path(json.loads(r.read_text())["input"]["path"]).name: json.loads(r.read_text())["status"] for r in reports}
    assert got == {a.name: "ok", missing.name: "failed", b.name: "ok"}
    md = (sweep / "summary.md").read_text()
    assert "2 ok, 1 failed" in md and "| missing.ply | failed: no such file" in md
