#!/usr/bin/env python3
"""One table for a batch: every run's report under a folder (a Hydra multirun).

    python scripts/aggregate.py <multirun_dir> [--out DIR]

Writes ``summary.csv`` (one row of flattened metrics per run), ``summary.md`` (one row
per mesh: status, holes filled, new vertices, distortion, energies, distance to the
input, time) and ``summary.png`` into ``--out`` (default: the folder).  The CLI runs it
by itself at the end of every multirun (:mod:`stages.aggregate`).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder")
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    from stages.aggregate import aggregate
    res = aggregate(Path(args.folder), Path(args.out) if args.out else None)
    if res["runs"] == 0:
        print(f"no report.json under {args.folder}", file=sys.stderr)
        return 2
    print(res["markdown"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
