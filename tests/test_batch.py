"""Batch runs through Hydra multirun (stages/cli.py, configs/dataset/): a folder of meshes
on the joblib launcher, fault isolation, the summary, resume, and launcher-independence."""
from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import DATA, shared


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-c", "from stages.cli import entry; entry()", *args],
                          cwd=cwd, capture_output=True, text=True, timeout=600)


@pytest.fixture()
def folder(tmp_path):
    d = tmp_path / "scans"
    d.mkdir()
    shutil.copy(DATA / "bunny_5k_holes.ply", d / "a_bunny.ply")
    shutil.copy(shared("kitten_genus1.off"), d / "b_kitten.off")
    shutil.copy(shared("face_scan.off"), d / "c face scan.off")  # a space in the name
    return d


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _sweep_meshes(folder: Path, sweep: Path, extra: list) -> dict:
    """Sweep ``folder`` into ``sweep`` with the launcher overrides ``extra``; the sha256 of
    every output mesh by run directory."""
    p = _cli("-m", "dataset=folder", f"dataset.path={folder}", f"hydra.sweep.dir={sweep}", "report_html=false",
             *extra, cwd=sweep.parent)
    assert p.returncode == 0, p.stdout + p.stderr
    return {m.parent.name: _sha(m) for m in sweep.glob("*/*_dde.ply")}


def test_folder_sweep_on_joblib_isolates_a_corrupt_file_and_resumes(folder, tmp_path):
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    (folder / "d_corrupt.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
    sweep = tmp_path / "sweep"
    p = _cli("-m", "dataset=folder", f"dataset.path={folder}", f"hydra.sweep.dir={sweep}",
             "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "report_html=false", cwd=tmp_path)
    assert p.returncode == 1, p.stdout + p.stderr  # one job failed: non-zero exit
    assert "sweep: 3 ok, 1 failed, 0 skipped" in p.stdout
    reports = {d.name: json.loads((d / "report.json").read_text()) for d in sweep.iterdir() if d.is_dir()
               and (d / "report.json").exists()}
    assert len(reports) == 4  # every job wrote its report, the failed one too
    status = {k: v["status"] for k, v in reports.items()}
    assert sorted(status.values()) == ["failed", "ok", "ok", "ok"]
    bad = next(v for v in reports.values() if v["status"] == "failed")
    assert "d_corrupt.ply" in bad["error"]["path"]
    md = (sweep / "summary.md").read_text()
    assert "3 ok, 1 failed, 4 runs" in md and (sweep / "summary.csv").exists()
    # resume: the three successful runs are skipped, the failed one is redone
    stamp = {k: (sweep / k / "report.json").stat().st_mtime_ns for k in reports}
    p2 = _cli("-m", "dataset=folder", f"dataset.path={folder}", f"hydra.sweep.dir={sweep}", "resume=true",
              "report_html=false", cwd=tmp_path)
    assert "sweep: 0 ok, 1 failed, 3 skipped" in p2.stdout, p2.stdout + p2.stderr
    for k, v in reports.items():
        same = (sweep / k / "report.json").stat().st_mtime_ns == stamp[k]
        assert same == (v["status"] == "ok")


def test_joblib_and_the_basic_launcher_give_byte_identical_meshes(folder, tmp_path):
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    runs = {name: _sweep_meshes(folder, tmp_path / name, extra)
            for name, extra in (("basic", []), ("joblib", ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]))}
    assert len(runs["basic"]) == 3 and runs["basic"] == runs["joblib"]


def test_dataset_folder_errors_are_clear(tmp_path):
    p = _cli("dataset=folder", f"dataset.path={tmp_path / 'nowhere'}", cwd=tmp_path)
    assert p.returncode == 2 and "no such folder" in p.stderr
    (tmp_path / "empty").mkdir()
    p = _cli("dataset=folder", f"dataset.path={tmp_path / 'empty'}", cwd=tmp_path)
    assert p.returncode == 2 and "no mesh matches" in p.stderr


def test_parameter_sweep(tmp_path):
    sweep = tmp_path / "sw"
    p = _cli("-m", f"input={DATA / 'bunny_5k_holes.ply'}", "optimize=newton,sqp", f"hydra.sweep.dir={sweep}",
             "report_html=false", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "sweep: 2 ok, 0 failed" in p.stdout
    methods = sorted(json.loads(r.read_text())["holes"][0]["optimizer"]["method"] for r in sweep.glob("*/report.json"))
    assert methods == ["newton", "sqp"]


def test_ray_launcher_gives_the_same_meshes(folder, tmp_path):
    """Hydra's Ray launcher on a local Ray instance (`make test-ray` installs it)."""
    pytest.importorskip("hydra_plugins.hydra_ray_launcher", reason="hydra-ray-launcher is not installed "
                        "(`make test-ray` or `pip install -e .[ray]`)")
    runs = {name: _sweep_meshes(folder, tmp_path / name, extra)
            for name, extra in (("basic", []), ("ray", ["hydra/launcher=ray", "+hydra.launcher.ray.init.num_cpus=2"]))}
    assert len(runs["ray"]) == 3 and runs["basic"] == runs["ray"]


def test_progress_prints_a_few_plain_lines_without_a_terminal(capsys):
    from stages.progress import Progress
    p = Progress(50, "dde: charts")
    for _ in range(50):
        p.update()
    p.close()
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines[-1] == "dde: charts: 50/50" and 5 <= len(lines) <= 11
    q = Progress(5, "small")  # small jobs say nothing
    q.update()
    assert capsys.readouterr().err == ""
