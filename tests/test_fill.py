"""Hole filling in one chart: exact on a plane, close on a sphere, better than harmonic."""
import numpy as np
import pytest

from conftest import cut, disc
from dde.errors import ResourceError, TriangulationError
from dde.fill import FillOptions, HoleFill, fill_holes_in_chart
from dde.topology import boundary_loops, is_edge_manifold
from dde.triangulate import points_in_polygon, triangulate_polygon


def _holed_disc(r_hole=0.35, max_area=0.002):
    UV, F = disc(1.0, max_area)
    keep = np.linalg.norm(UV[F].mean(1), axis=1) > r_hole
    UV, F, _ = cut(UV, F, keep)
    return UV, F


def _mean_edge(V, F):
    q = V[F]
    return float(np.mean(np.linalg.norm(q - q[:, [1, 2, 0]], axis=2)))


def test_hole_in_plane_is_filled_exactly_in_the_plane():
    UV, F = _holed_disc()
    V = np.c_[UV, np.zeros(len(UV))] @ np.array([[1, 0, 0], [0, 0.6, 0.8], [0, -0.8, 0.6]]).T
    hole = boundary_loops(F, len(V))[1].vertices
    _, (r,) = fill_holes_in_chart(V, F, [hole])
    assert isinstance(r, HoleFill) and r.points.shape[0] > 50
    normal = np.array([0, 0.8, 0.6])  # the third column of the rotation
    assert np.max(np.abs(r.points @ normal)) < 1e-12
    # closed and manifold once merged
    Fm = np.vstack([F, r.faces])
    assert is_edge_manifold(Fm)
    assert len(boundary_loops(Fm, len(V) + r.points.shape[0])) == 1


def test_hole_in_sphere_is_filled_close_to_the_sphere():
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=40)
    V = np.asarray(m.vertices)
    F = np.asarray(m.triangles).astype(np.int64)
    c = V[F].mean(1)
    keep = c @ np.array([0.0, 0.6, 0.8]) < np.cos(0.45)  # a cap of 0.45 rad removed
    V, F, _ = cut(V, F, keep)
    V = V / np.linalg.norm(V, axis=1, keepdims=True)
    centre = np.array([0.0, 0.6, 0.8])
    ring = (V[F] @ centre > np.cos(0.9)).all(1)  # the chart: a ring around the hole
    Vc, Fc, _ = cut(V, F, ring)
    loops = boundary_loops(Fc, len(Vc))
    hole = min(loops, key=lambda L: np.linalg.norm(Vc[L.vertices].mean(0) - centre)).vertices
    _, (r,) = fill_holes_in_chart(Vc, Fc, [hole])
    h = _mean_edge(Vc, Fc)
    err = np.abs(np.linalg.norm(r.points, axis=1) - 1.0)
    err0 = np.abs(np.linalg.norm(r.initial_points, axis=1) - 1.0)
    assert np.max(err) < 0.1 * h, (np.max(err), h)
    assert np.max(err) < 0.5 * np.max(err0)  # the MES fill beats the harmonic guess


def test_smooth_height_field_fill_improves_on_harmonic_guess():
    """From the harmonic guess (a membrane, C⁰ at the rim) the MES fill is far closer to
    the height field (NOTES.md prototype: about 11x; measured 1.2e-2 -> 4.7e-4).  From the
    default biharmonic guess (already 3.5e-4 away) it reaches the same accuracy, at a lower
    energy (a deeper minimum along the start's normals)."""
    UV, F = _holed_disc()
    z = lambda p: 0.3 * np.sin(1.5 * p[:, 0]) * np.cos(p[:, 1]) + 0.2 * p[:, 0] ** 2
    V = np.c_[UV, z(UV)]
    hole = boundary_loops(F, len(V))[1].vertices
    _, (r,) = fill_holes_in_chart(V, F, [hole], options=FillOptions(initial_guess="harmonic"))
    e0 = np.max(np.abs(r.initial_points[:, 2] - z(r.initial_points)))
    e1 = np.max(np.abs(r.points[:, 2] - z(r.points)))
    assert e1 < e0 / 5  # NOTES.md prototype: about 11x better
    assert r.optimizer.energy_final < r.optimizer.energy_initial
    assert np.all(np.diff(r.optimizer.energy_trace) <= 0)
    _, (b,) = fill_holes_in_chart(V, F, [hole])
    assert FillOptions().initial_guess == "biharmonic" and b.optimizer.energy_final < r.optimizer.energy_final
    assert np.max(np.abs(b.initial_points[:, 2] - z(b.initial_points))) < e0 / 10
    assert np.max(np.abs(b.points[:, 2] - z(b.points))) < 1.2 * e1
    assert np.all(np.diff(b.optimizer.energy_trace) <= 0)


def test_triangulation_keeps_boundary_and_respects_area():
    th = np.linspace(0, 2 * np.pi, 30, endpoint=False)[::-1]  # clockwise, like a hole
    P = np.c_[np.cos(th), np.sin(th)]
    t = triangulate_polygon(P, 0.01)
    assert t.points.shape[0] > 0
    Q = np.vstack([P, t.points])
    q = Q[t.faces]
    area = 0.5 * ((q[:, 1, 0] - q[:, 0, 0]) * (q[:, 2, 1] - q[:, 0, 1]) - (q[:, 1, 1] - q[:, 0, 1]) * (q[:, 2, 0] - q[:, 0, 0]))
    assert np.all(area > 0)
    # triangles that do not touch the outline are refined to the target area; those on it
    # cannot always be split because the outline keeps its vertices (Triangle's -Y), unless
    # every_triangle (the next test)
    inner = (t.faces >= P.shape[0]).all(1)
    assert inner.sum() > 10 and np.max(area[inner]) <= 0.01 + 1e-12
    assert np.all(np.linalg.norm(t.points, axis=1) < 1 - 1e-9)  # no Steiner point on the boundary
    assert area.sum() == pytest.approx(abs(0.5 * np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1])))


@pytest.mark.parametrize("angle", [34.5, 45.0, -1.0, float("nan")])
def test_a_minimum_angle_triangle_may_not_end_on_is_refused(angle):
    """Triangle's quality refinement is not guaranteed to end above about 34 degrees (a
    fill at 45 ran on without end): the library refuses such a bound at once."""
    th = np.linspace(0, 2 * np.pi, 30, endpoint=False)[::-1]
    with pytest.raises(ValueError, match="min_angle_deg must be in"):
        triangulate_polygon(np.c_[np.cos(th), np.sin(th)], 0.01, min_angle_deg=angle)
    assert triangulate_polygon(np.c_[np.cos(th), np.sin(th)], 0.01, min_angle_deg=34.0).faces.size


def test_a_small_hole_whose_triangles_triangle_leaves_too_large_gets_new_vertices():
    """A 6-edge hole cut in Geometry Central's ``bob_small.ply`` (its parameter-space
    outline, from the accuracy protocol): with no point allowed on the outline (``-Y``),
    Triangle left a triangle 1.7 times the target area and added no vertex, so the fill
    was a flat patch with nothing for the MES energy to move.  Every triangle now meets
    the target (``fill.outline_area``: ``empty``, the default, refines a hole Triangle
    gives no vertex; ``all``, every hole: paper §2.2 step 4 to the letter), through new
    vertices strictly inside; on the disc of the test above, which Triangle refines,
    ``empty`` changes nothing and ``all`` splits the triangles left on its outline."""
    P = np.array([[0.70257229, 0.17942234], [0.58901796, 0.24485008], [0.72176799, 0.30816356],
                  [0.85255545, 0.32766498], [0.97056661, 0.28047682], [0.92085231, 0.20443473]])
    target = 0.008377621241610065
    plain = triangulate_polygon(P, target, outline_area="none")
    assert plain.points.shape[0] == 0  # what Triangle alone gives
    for mode in ("all", "empty"):  # empty: the pipeline's default (Triangle added no vertex)
        t = triangulate_polygon(P, target, outline_area=mode)
        assert t.points.shape[0] >= 1
    # a hole given a vertex (a chord split's, step 6's) is not empty: as Triangle leaves it
    given = np.array([[0.8, 0.25]])
    np.testing.assert_array_equal(triangulate_polygon(P, target, outline_area="empty", interior_points=given).faces,
                                  triangulate_polygon(P, target, outline_area="none", interior_points=given).faces)
    q = np.vstack([P, t.points])[t.faces]
    area = 0.5 * np.abs((q[:, 1, 0] - q[:, 0, 0]) * (q[:, 2, 1] - q[:, 0, 1])
                        - (q[:, 1, 1] - q[:, 0, 1]) * (q[:, 2, 0] - q[:, 0, 0]))
    assert t.points.shape[0] >= 1 and area.max() <= target * (1 + 1e-9)
    assert points_in_polygon(t.points, P).all()
    hexagon = abs(0.5 * np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1]))
    assert area.sum() == pytest.approx(hexagon)
    th = np.linspace(0, 2 * np.pi, 30, endpoint=False)[::-1]
    D = np.c_[np.cos(th), np.sin(th)]
    d = triangulate_polygon(D, 0.01, outline_area="all")
    assert triangulate_polygon(D, 0.01, outline_area="empty").points.shape[0] == \
        triangulate_polygon(D, 0.01, outline_area="none").points.shape[0]
    q = np.vstack([D, d.points])[d.faces]
    area = 0.5 * np.abs((q[:, 1, 0] - q[:, 0, 0]) * (q[:, 2, 1] - q[:, 0, 1])
                        - (q[:, 1, 1] - q[:, 0, 1]) * (q[:, 2, 0] - q[:, 0, 0]))
    assert area.max() <= 0.01 * (1 + 1e-9) and np.all(np.linalg.norm(d.points, axis=1) < 1 - 1e-9)


def test_self_intersecting_outline_is_refused():
    P = np.array([[0, 0], [2, 2], [2, 0], [0, 1]], float)  # a bow-tie
    with pytest.raises(TriangulationError, match="intersects itself"):
        triangulate_polygon(P, 0.1)


def test_resource_guard_refuses_huge_holes():
    th = np.linspace(0, 2 * np.pi, 30, endpoint=False)
    with pytest.raises(ResourceError, match="max_new_vertices"):
        triangulate_polygon(np.c_[np.cos(th), np.sin(th)], 1e-6, max_new_vertices=1000)


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
def test_refinement_does_not_depend_on_units(scale):
    """Triangle's switches take no exponent: a target area of 8e-05 must not read as 8."""
    th = np.linspace(0, 2 * np.pi, 30, endpoint=False)[::-1]
    P = scale * np.c_[np.cos(th), np.sin(th)]
    t = triangulate_polygon(P, 0.01 * scale**2)
    assert 100 < t.points.shape[0] < 400


def test_a_pinched_loop_with_a_lobe_turned_inside_out_is_refused_by_the_triangulation():
    """A loop through one vertex twice is triangulated lobe by lobe; a lobe that turns the
    other way than the whole outline would be filled inside out (Triangle's faces are
    counter-clockwise), its new faces on the side of the old ones."""
    from dde.fill import _triangulate_hole

    # a figure-eight at vertex 0 (ids): a large clockwise lobe and a small one that is
    # counter-clockwise; the whole outline is still clockwise
    big = np.array([[0.0, 0.0], [0.0, 2.0], [2.0, 2.0], [2.0, 0.0]])       # clockwise
    small = np.array([[0.0, 0.0], [-0.5, -0.2], [-0.2, -0.5]])[1:]           # then back to 0
    P = np.vstack([big, [[0.0, 0.0]], small])
    loop = np.arange(P.shape[0])
    ids = np.array([0, 1, 2, 3, 0, 4, 5])
    from dde.triangulate import polygon_signed_area
    assert polygon_signed_area(P) < 0 and polygon_signed_area(P[[4, 5, 6]]) > 0
    with pytest.raises(TriangulationError, match="lobes turn the other way"):
        _triangulate_hole(P, loop, ids, np.zeros(0, dtype=np.int64), 0.1, FillOptions())
    # both lobes clockwise: triangulated, every new face counter-clockwise in UV
    P2 = np.vstack([big, [[0.0, 0.0]], small[::-1]])
    tri = _triangulate_hole(P2, loop, ids, np.zeros(0, dtype=np.int64), 0.1, FillOptions())
    Q = np.vstack([P2, tri.points])
    d1, d2 = Q[tri.faces[:, 1]] - Q[tri.faces[:, 0]], Q[tri.faces[:, 2]] - Q[tri.faces[:, 0]]
    assert np.all(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] > 0)


def test_an_inconsistent_local_system_fails_its_attempt_so_the_next_parameterization_is_tried(monkeypatch):
    """A TopologyError from the local system of one attempt (new faces that duplicate a
    directed edge of the old ones) is that parameterization's failure: the hole goes on to
    the fallbacks instead of the whole attempt chain ending there."""
    import dde.fill as fill
    from dde.errors import TopologyError

    UV, F = _holed_disc()
    V = np.c_[UV, np.zeros(len(UV))]
    hole = boundary_loops(F, len(V))[1].vertices
    real = fill._fill_in_uv
    kinds = []

    def first_fails(*a, **k):
        kinds.append(k["kind"])
        if len(kinds) == 1:
            raise TopologyError("a directed edge is used by two faces (inconsistent orientation or non-manifold edge)")
        return real(*a, **k)

    monkeypatch.setattr(fill, "_fill_in_uv", first_fails)
    _, (r,) = fill_holes_in_chart(V, F, [hole], options=FillOptions(projection_fallback=True))
    assert isinstance(r, HoleFill) and kinds[0] == "lscm" and len(kinds) == 2
    assert r.parameterization == kinds[1] != "lscm"
    # without fallbacks the hole fails with a TriangulationError that says why
    kinds.clear()
    _, (r,) = fill_holes_in_chart(V, F, [hole], options=FillOptions(projection_fallback=False))
    assert not isinstance(r, HoleFill)
    assert "TriangulationError" in r.reason and "directed edge" in r.reason


def test_outline_area_keeps_every_new_triangle_to_the_target_through_the_fill():
    """``FillOptions.outline_area="all"`` (``fill.outline_area``) through the whole fill,
    steps 4-6: on a cap of a sphere with a small hole, every new triangle is at most the
    target area in parameter space (Triangle alone and step 6's re-triangulations leave
    triangles on the outline larger), and the fill still closes the hole."""
    import dataclasses

    UV, F = disc(1.0, 0.004, 60)
    V = np.c_[UV, np.sqrt(4.0 - (UV ** 2).sum(1))]  # on the sphere of radius 2
    c = (UV[F].mean(1) - [0.3, 0.1])
    keep = (c[:, 0] / 0.09) ** 2 + (c[:, 1] / 0.16) ** 2 > 1.0  # an elliptic hole of a few faces
    Vh, Fh, _ = cut(V, F, keep)
    loops = boundary_loops(Fh, len(Vh))
    hole = min((L.vertices for L in loops), key=len)
    worst = {}
    for on in (False, True):
        opts = dataclasses.replace(FillOptions(), outline_area="all" if on else "none")
        UVc, (r,) = fill_holes_in_chart(Vh, Fh, [hole], options=opts)
        assert isinstance(r, HoleFill)
        Q = np.vstack([UVc, r.uv])
        q = Q[r.faces]
        area = 0.5 * np.abs((q[:, 1, 0] - q[:, 0, 0]) * (q[:, 2, 1] - q[:, 0, 1])
                            - (q[:, 1, 1] - q[:, 0, 1]) * (q[:, 2, 0] - q[:, 0, 0]))
        worst[on] = area.max() / r.target_area
        Fa = np.vstack([Fh, r.faces])
        assert len(boundary_loops(Fa, len(Vh) + r.points.shape[0])) == len(loops) - 1 and is_edge_manifold(Fa)
    assert worst[True] <= 1 + 1e-9 < worst[False]
