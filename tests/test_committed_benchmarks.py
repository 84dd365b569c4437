"""The committed benchmark tables are what their scripts write from the committed JSON.

Each ``scripts/bench_*.py`` with ``--report-only`` rewrites its Markdown from its JSON; the
committed ``benchmarks/*.md`` must be exactly that, so a table is never edited by hand and a
change of a script's report (a section dropped: ``bench_accuracy --report-only`` once left out
the fragments) shows here.  No benchmark is re-run: this reads the JSON only.
"""
from __future__ import annotations

import shutil
import subprocess
import sys

import pytest

from conftest import ROOT

TABLES = [("bench_accuracy.py", "accuracy"), ("bench_optimizers.py", "optimizers"),
          ("bench_scale.py", "scale"), ("bench_mesh_independence.py", "mesh_independence")]


@pytest.mark.parametrize("script, name", TABLES)
def test_the_committed_table_is_its_scripts_report_of_the_committed_json(tmp_path, script, name):
    src = ROOT / "benchmarks"
    shutil.copy(src / f"{name}.json", tmp_path / f"{name}.json")
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / script), "--report-only", "--out", str(tmp_path)],
                         capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (tmp_path / f"{name}.md").read_text() == (src / f"{name}.md").read_text()
