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


def _sphere(resolution=12):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=resolution)
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.triangles, dtype=np.int64)


def test_a_base_read_as_a_soup_is_welded_and_two_bases_of_one_name_do_not_share_a_cache(tmp_path):
    """A binary STL reads as a soup of one-face pieces: it was refused as "8656 boundary
    loops, 8656 pieces" (CGAL's pig.stl), while the preparation welds it.  Both now weld
    the same way.  And the cached meshes were named by the base's stem alone, so
    ``pig.off`` and then ``pig.stl`` (or an edited file) got the first one's cache."""
    from stages.io import write_mesh

    V, F = _sphere()
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    soup = tmp_path / "a" / "ball.ply"
    write_mesh(soup, V[F.reshape(-1)], np.arange(F.size).reshape(-1, 3))
    assert bs.base_problem(soup) is None
    V2, F2, _ = bs.subdivided(soup, 600, tmp_path / "cache")
    assert bs._closed_manifold(V2, F2)
    other = tmp_path / "b" / "ball.ply"  # same name, another surface: a flattened ball
    write_mesh(other, V * [1.0, 1.0, 0.3], F)
    V3, _, _ = bs.subdivided(other, 600, tmp_path / "cache")
    assert np.ptp(V3[:, 2]) < 0.7 < np.ptp(V2[:, 2])


def test_one_mesh_size_and_one_hole_size_give_a_report_without_exponents(tmp_path):
    """With one size in each series there is nothing to fit: the run ended in
    ``KeyError: 'hole_exponent'`` after measuring everything."""
    from stages.io import write_mesh

    V, F = _sphere(20)
    p = tmp_path / "ball.ply"
    write_mesh(p, V, F)
    out = tmp_path / "out"
    assert bs.main(["--base", str(p), "--sizes", "3000", "--holes", "3", "--hole-radii-edges", "4",
                    "--hole-mesh-size", "3000", "--no-hole-process", "--repeat", "1", "--cache", str(tmp_path / "c"),
                    "--out", str(out)]) == 0
    md = (out / "scale.md").read_text()
    assert "needs holes of two sizes or more" in md and "needs two mesh sizes or more" in md
