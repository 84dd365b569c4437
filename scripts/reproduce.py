#!/usr/bin/env python3
"""Re-run a saved run from its manifest and report any difference.

    python scripts/reproduce.py <run_dir> [--keep DIR]

Reads ``<run_dir>/manifest.json`` (the resolved config, the code's git commit, the
package versions, the sha256 of the input and of the outputs), checks that the input
is unchanged, runs the same config into a new directory, and compares: the output
mesh's sha256, every number of ``report.json`` except timings and paths, and the code
and package versions.  Exit status 0 when everything matches, 1 otherwise.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _strip(d, volatile):
    if isinstance(d, dict):
        return {k: _strip(v, volatile) for k, v in d.items() if not any(t in k for t in volatile)}
    if isinstance(d, list):
        return [_strip(x, volatile) for x in d]
    return d


def diff(a, b, path="") -> list:
    out = []
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'the new run' if k in b else 'the saved run'}")
            else:
                out += diff(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: {len(a)} items, now {len(b)}")
        else:
            for i, (x, y) in enumerate(zip(a, b)):
                out += diff(x, y, f"{path}[{i}]")
    elif a != b:
        out.append(f"{path}: {a!r} -> {b!r}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--keep", help="write the new run here instead of a temporary folder")
    args = ap.parse_args(argv)
    from omegaconf import OmegaConf
    from stages.io import sha256
    from stages.pipeline import run_pipeline
    from stages.provenance import VOLATILE, git_state
    from stages.cli import register_resolvers

    register_resolvers()
    run = Path(args.run_dir)
    man = json.loads((run / "manifest.json").read_text())
    old = json.loads((run / "report.json").read_text())
    problems = []
    inp = Path(man["input"]["path"])
    if not inp.is_file():
        print(f"the input {inp} is gone", file=sys.stderr)
        return 1
    if sha256(inp) != man["input"]["sha256"]:
        problems.append(f"the input {inp} changed since the run (sha256 differs)")
    g = git_state()
    if g.get("commit") != man["git"].get("commit"):
        problems.append(f"code: run at commit {man['git'].get('commit')}, now {g.get('commit')}")
    new_dir = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="dde-reproduce-"))
    cfg = OmegaConf.create(man["config"])
    cfg.output_dir = str(new_dir)
    rep = run_pipeline(cfg, new_dir)
    for k in ("versions",):
        problems += [f"versions{d}" for d in diff(old.get(k), rep.get(k))]
    old_mesh = man["outputs"].get(Path(old["output"]["path"]).name)
    new_mesh = sha256(Path(rep["output"]["path"]))
    if old_mesh != new_mesh:
        problems.append(f"output mesh sha256 {old_mesh} -> {new_mesh}")
    vol = VOLATILE + ("versions", "config")
    problems += diff(_strip(old, vol), _strip(rep, vol), "report")
    if problems:
        print(f"{len(problems)} differences:")
        for p in problems[:200]:
            print("  " + p)
        return 1
    print(f"reproduced: same mesh (sha256 {new_mesh[:16]}...) and same report, timings aside ({new_dir})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
