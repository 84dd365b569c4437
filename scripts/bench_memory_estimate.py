#!/usr/bin/env python
"""Check the memory estimate of :func:`dde.linalg.factor_memory_estimate` against
measured factorizations.

Matrices: the SQP matrix ``2 Q_ff`` of the MES energy (``weighting=consistent``) on an
``m x m`` grid patch of the height field ``z = 0.2 sin(3u)``, every vertex farther than
0.02 from the patch's edge free (``--sizes``, default 30 60 120 250 500 700), and, with
``--xyz``, the coordinate system ``2Q_ff ⊗ 1_3 + ε I`` (3x3 blocks, the sparsity of
Newton's Hessian with ``dof=xyz``) up to m = 250.

For each: the number of entries of the factor SuperLU makes with the symmetric
minimum-degree ordering (``MMD_AT_PLUS_A``, ``SymmetricMode``), the fill estimate
``factor_fill_ratio(n) * nnz(tril(A))`` and their ratio; and, each factorization in a
fresh process, the resident memory it adds (``VmRSS`` after minus before, Linux) for
cholespy and SuperLU, next to the byte estimate.  Figures are from one run.

Writes ``benchmarks/memory_estimate.json`` and ``benchmarks/memory_estimate.md`` (``--out``).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def mes_system(m: int, xyz: bool = False):
    import scipy.sparse as sp
    from dde.energy import MESEnergy
    from dde.optimize import _SQPMatrix
    u, v = np.meshgrid(np.linspace(0, 1, m), np.linspace(0, 1, m), indexing="ij")
    UV = np.c_[u.ravel(), v.ravel()]
    i, j = np.meshgrid(np.arange(m - 1), np.arange(m - 1), indexing="ij")
    a, b = (i * m + j).ravel(), ((i + 1) * m + j).ravel()
    F = np.r_[np.c_[a, b, b + 1], np.c_[a, b + 1, a + 1]]
    V = np.c_[UV, 0.2 * np.sin(3 * UV[:, 0])]
    free = (UV.min(1) > 0.02) & (UV.max(1) < 0.98)
    en = MESEnergy.build(UV, F, weighting="consistent", free=free)
    M = _SQPMatrix(en, np.nonzero(free)[0], None)(V).tocsc()
    if xyz:
        M = (sp.kron(M, np.ones((3, 3))) + sp.identity(3 * M.shape[0]) * 1e-3 * M.diagonal().max()).tocsc()
    return M


def _child(m: int, xyz: bool, backend: str) -> None:
    """In a fresh process: the resident memory a factorization adds, in bytes."""
    import re
    from dde.linalg import factorize

    def rss() -> int:
        return 1024 * int(re.search(r"VmRSS:\s+(\d+)", Path("/proc/self/status").read_text()).group(1))
    A = mes_system(m, xyz).tocsr()
    r0 = rss()
    solve = factorize(A, backend=backend)  # noqa: F841 (kept alive for the measurement)
    print(rss() - r0)


def measured_rss(m: int, xyz: bool, backend: str) -> float | None:
    if not Path("/proc/self/status").exists():
        return None
    p = subprocess.run([sys.executable, __file__, "--child", str(m), str(int(xyz)), backend],
                       capture_output=True, text=True, timeout=3600)
    return float(p.stdout.strip()) if p.returncode == 0 and p.stdout.strip() else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="*", default=[30, 60, 120, 250, 500, 700])
    ap.add_argument("--xyz", action="store_true", help="also the 3x3-block systems, up to m = 250")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "memory_estimate")
    ap.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        _child(int(a.child[0]), bool(int(a.child[1])), a.child[2])
        return
    import scipy.sparse.linalg as sla
    from dde.linalg import factor_fill_ratio, factor_memory_estimate, is_available
    from stages.io import write_json, write_text
    from stages.pipeline import versions
    rows = []
    cases = [(m, False) for m in a.sizes] + ([(m, True) for m in a.sizes if m <= 250] if a.xyz else [])
    for m, xyz in cases:
        A = mes_system(m, xyz)
        n = A.shape[0]
        lu = sla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
        low = (A.nnz + n) / 2
        row = {"grid": m, "system": "xyz" if xyz else "per vertex", "n": n, "nnz": int(A.nnz),
               "factor_nnz_mmd": int(lu.L.nnz), "fill_mmd": lu.L.nnz / low, "fill_estimate": factor_fill_ratio(n),
               "estimate_over_measured": factor_fill_ratio(n) * low / lu.L.nnz}
        del lu
        for backend in ("cholespy", "superlu"):
            if not is_available(backend):
                continue
            est = factor_memory_estimate(A, backend)
            got = measured_rss(m, xyz, backend)
            row[f"{backend}_estimate_mb"] = est / 1e6
            row[f"{backend}_rss_mb"] = None if got is None else got / 1e6
        rows.append(row)
        print(row, flush=True)
    head = ("| grid | system | n | nnz(A) | nnz(L) MMD | fill MMD | fill estimate | estimate / measured | "
            "cholespy est. MB | cholespy RSS MB | SuperLU est. MB | SuperLU RSS MB |")
    lines = ["# Memory estimate of a sparse factorization", "",
             "`python scripts/bench_memory_estimate.py " + " ".join(sys.argv[1:]) + "` "
             "(dde/linalg.py: `factor_fill_ratio`, `factor_memory_estimate`). One run.", "",
             head, "|" + "---|" * (head.count("|") - 1)]

    def f(x, d=1):
        return "n/a" if x is None else f"{x:.{d}f}"
    for r in rows:
        lines.append(f"| {r['grid']} | {r['system']} | {r['n']} | {r['nnz']} | {r['factor_nnz_mmd']} | "
                     f"{r['fill_mmd']:.2f} | {r['fill_estimate']:.2f} | {r['estimate_over_measured']:.2f} | "
                     f"{f(r.get('cholespy_estimate_mb'))} | {f(r.get('cholespy_rss_mb'))} | "
                     f"{f(r.get('superlu_estimate_mb'))} | {f(r.get('superlu_rss_mb'))} |")
    lines += ["", "`fill MMD`: nnz(L) / nnz(tril A) of SuperLU's symmetric minimum-degree factor; "
              "`fill estimate`: `factor_fill_ratio(n)`. The RSS columns are the resident memory a "
              "factorization adds in a fresh process (after building the matrix): freed heap pages are "
              "reused, so they under-measure and vary between runs (cholespy at n = 230 400: 316 to 503 MB "
              "over three runs). The estimate is what `optimize.max_memory_gb` is compared with.", ""]
    table = "\n".join(lines)
    print(table)
    write_text(a.out.with_suffix(".md"), table)
    write_json(a.out.with_suffix(".json"), {"rows": rows, "versions": versions(("numpy", "scipy", "cholespy"))})


if __name__ == "__main__":
    main()
