"""``scripts/bench_scale.py`` on a base mesh of the user's (issue 4): what it accepts,
and a clear refusal, naming the file, for what it cannot use."""
from __future__ import annotations

import sys

import numpy as np

from conftest import ROOT, DATA

sys.path.insert(0, str(ROOT / "scripts"))

import bench_scale as bs  # noqa: E402
from dde.topology import count_pinched_vertices  # noqa: E402


def _pinched_sphere():
    """A closed sphere whose two poles are one vertex: one surface, with a pinched vertex
    (as the pipeline leaves where two sheets of a scan touch)."""
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=12)
    V, F = np.asarray(m.vertices), np.asarray(m.triangles)
    top, bottom = int(np.argmax(V[:, 2])), int(np.argmin(V[:, 2]))
    F = np.where(F == bottom, top, F)
    keep = np.setdiff1d(np.arange(len(V)), [bottom])
    remap = np.full(len(V), -1)
    remap[keep] = np.arange(keep.size)
    return V[keep], remap[F]


def test_an_open_base_is_refused_with_the_way_to_close_it(tmp_path, capsys):
    """The benchmark cuts its holes into a closed surface and counts them; an open scan
    used to end in a traceback ("the decimated base is not a closed manifold")."""
    p = DATA / "bunny_5k_holes.ply"
    why = bs.base_problem(p)
    assert why.startswith(str(p)) and "boundary loops" in why and "dde-pipeline input=" in why
    assert bs.main(["--base", str(p), "--sizes", "10000", "--out", str(tmp_path)]) == 2
    assert "boundary loops" in capsys.readouterr().err


def test_a_base_with_a_pinched_vertex_is_split_and_subdivided(tmp_path):
    """A closed scan as the pipeline outputs it can keep a pinched vertex; Open3D's
    decimation of it was refused as not manifold.  The vertex is split (one per fan),
    the decimated and the subdivided meshes are closed manifolds, and ``how`` says so."""
    from stages.io import write_mesh

    V, F = _pinched_sphere()
    assert count_pinched_vertices(F, len(V)) == 1
    p = tmp_path / "pinched.ply"
    write_mesh(p, V, F)
    assert bs.base_problem(p) is None
    for target in (60, 500):  # decimated, then subdivided
        V2, F2, how = bs.subdivided(p, target, tmp_path / "cache")
        assert bs._closed_manifold(V2, F2) and "1 pinched vertices split" in how
