#!/usr/bin/env python3
"""Throughput of a folder sweep: serial, joblib with 2 jobs, and Ray on 2 local CPUs.

    python scripts/bench_batch.py [--meshes 20] [--out benchmarks]

A folder of ``--meshes`` scans (copies of the demo scan and of the small scans of
``../shared/data`` when it is there) is repaired with ``dde-pipeline -m dataset=folder``
on the basic launcher (serial), on ``hydra/launcher=joblib`` with ``n_jobs=2``, and on
``hydra/launcher=ray`` when hydra-ray-launcher is installed (``pip install .[ray]``).
Prints meshes per minute, the speed-up over serial and the overhead per job (wall time
minus the sum of the jobs' own ``seconds_total``, per job).  Target of the issue: a
joblib speed-up of at least 1.7x on 2 cores.  Writes ``batch.md`` and ``batch.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHARED = Path(os.environ.get("DDE_SHARED_DATA", ROOT.parent / "shared" / "data"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--meshes", type=int, default=20)
    ap.add_argument("--out", default=str(ROOT / "benchmarks"))
    args = ap.parse_args(argv)
    src = [ROOT / "data" / "bunny_5k_holes.ply"]
    for name in ("kitten_genus1.off", "face_scan.off", "screwdriver.ply"):
        if (SHARED / name).exists():
            src.append(SHARED / name)
    work = Path(tempfile.mkdtemp(prefix="dde-batch-"))
    folder = work / "scans"
    folder.mkdir()
    for i in range(args.meshes):  # a folder of copies
        s = src[i % len(src)]
        shutil.copy(s, folder / f"{i:03d}_{s.name}")
    launchers = [("serial", []), ("joblib n_jobs=2", ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"])]
    try:
        import hydra_plugins.hydra_ray_launcher  # noqa: F401
        launchers.append(("ray, 2 CPUs", ["hydra/launcher=ray", "+hydra.launcher.ray.init.num_cpus=2"]))
    except ImportError:
        pass
    rows = []
    for name, extra in launchers:  # one sweep per launcher
        sweep = work / name.split()[0]
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-c", "from stages.cli import entry; entry()", "-m", "dataset=folder",
                            f"dataset.path={folder}", f"hydra.sweep.dir={sweep}", "report_html=false", *extra],
                           capture_output=True, text=True, cwd=work)
        wall = time.perf_counter() - t0
        reps = [json.loads(r.read_text()) for r in sweep.glob("*/report.json")]
        jobs = sum(r.get("seconds_total", 0.0) for r in reps)
        rows.append({"launcher": name, "wall_seconds": wall, "jobs": len(reps),
                     "ok": sum(r.get("status") == "ok" for r in reps), "exit": p.returncode,
                     "job_seconds_sum": jobs, "meshes_per_minute": 60.0 * len(reps) / wall,
                     "overhead_per_job_s": (wall - jobs / (2 if "2" in name else 1)) / max(len(reps), 1)})
        print(f"{name}: {wall:.1f} s for {len(reps)} meshes ({rows[-1]['ok']} ok)", flush=True)
    base = rows[0]["wall_seconds"]
    for r in rows:
        r["speedup_vs_serial"] = base / r["wall_seconds"]
    lines = ["# Batch throughput (Hydra multirun over a folder)", "",
             f"Produced by `python scripts/bench_batch.py --meshes {args.meshes}` on {platform.platform()} "
             f"({os.cpu_count()} CPUs), {time.strftime('%Y-%m-%d %H:%M')}; meshes: copies of "
             + ", ".join(s.name for s in src) + ".", "",
             "| launcher | meshes | ok | wall time | meshes / minute | speed-up vs serial | overhead per job |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['launcher']} | {r['jobs']} | {r['ok']} | {r['wall_seconds']:.1f} s | "
                     f"{r['meshes_per_minute']:.1f} | {r['speedup_vs_serial']:.2f}x | {r['overhead_per_job_s']:.2f} s |")
    jl = next((r for r in rows if r["launcher"].startswith("joblib")), None)
    if jl:
        lines += ["", f"Target: joblib speed-up >= 1.7x on 2 cores: {jl['speedup_vs_serial']:.2f}x, "
                      f"{'met' if jl['speedup_vs_serial'] >= 1.7 else '**missed**'}."]
    if len(rows) < 3:
        lines += ["", "Ray: not measured (hydra-ray-launcher is not installed; `pip install .[ray]`)."]
    md = "\n".join(lines) + "\n"
    print()
    print(md)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "batch.md").write_text(md)
    (out / "batch.json").write_text(json.dumps({"rows": rows}, indent=2))
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
