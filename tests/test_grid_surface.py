"""surface = "grid": a shell given as a structured grid of points (geometry/grid.py).

The spline is checked against polynomials and the circle (its orders), the recovery of
the grid from a shuffled quad mesh, and the Sze §3.8 roof given as points against the
analytic cylinder patch of the same scene (limit loads within 0.5 %, the issue's bound)."""
import tomllib

import meshio
import numpy as np
import pytest

from conftest import RUNS
from ancf_petsc.geometry.grid import GridSurface, spline_slopes_matrix, structured_from_quads
from ancf_petsc.io.scene import SceneError, validate
from ancf_petsc.model import ModelError, build_model

ROOF_R, ROOF_ANGLES, ROOF_AXIAL = 2540.0, (84.27042204869177, 90.0), (0.0, 254.0)


def roof_points(nu1=9, nv1=9):
    """Points and quads of the Sze §3.8 quarter roof (runs/sze_3_8_hinged_roof.toml's
    cylinder: axis y, angle from +x towards +z), u along the angle, u fastest."""
    th = np.radians(np.linspace(*ROOF_ANGLES, nu1))
    y = np.linspace(*ROOF_AXIAL, nv1)
    T, Y = np.meshgrid(th, y)
    P = np.stack([ROOF_R * np.cos(T), Y, ROOF_R * np.sin(T)], -1).reshape(-1, 3)
    i, j = (a.ravel() for a in np.meshgrid(np.arange(nu1 - 1), np.arange(nv1 - 1)))
    quads = np.stack([i + nu1 * j, i + 1 + nu1 * j, i + 1 + nu1 * (j + 1), i + nu1 * (j + 1)], 1)
    return P, quads


def test_spline_slopes_are_exact_for_cubics_and_fourth_order_on_smooth_lines():
    x = lambda n, h: np.arange(n) * h
    for n in (4, 5, 9, 17):                              # not-a-knot reproduces cubics
        t = x(n, 0.3)
        y, dy = 2 - t + 0.5 * t**2 - 0.7 * t**3, -1 + t - 2.1 * t**2
        assert np.allclose(spline_slopes_matrix(n, 0.3) @ y, dy, rtol=0, atol=1e-12)
    t = x(3, 0.5)                                        # 3 points: the parabola; 2: the line
    assert np.allclose(spline_slopes_matrix(3, 0.5) @ (t**2 - t), 2 * t - 1, atol=1e-14)
    assert np.allclose(spline_slopes_matrix(2, 0.5) @ np.array([1.0, 2.0]), 2.0, atol=1e-14)
    # sin over a period: the periodic and the not-a-knot slopes converge at order 4
    errors = {True: [], False: []}
    for n in (17, 33, 65):
        t = np.linspace(0, 2 * np.pi, n)
        for periodic in (True, False):
            errors[periodic].append(np.abs(spline_slopes_matrix(n, t[1], periodic) @ np.sin(t) - np.cos(t)).max())
    for e in errors.values():
        orders = np.log2(np.array(e[:-1]) / np.array(e[1:]))
        assert np.all(orders > 3.8), orders


def test_grid_surface_interpolates_a_cylinder_at_fourth_order():
    """Between the points the spline surface stays on the cylinder to O(h⁴) (radius error
    at the cell centres), its slope r_u tangent to O(h³); at the points it is the points."""
    R, errs, tangency = 2.0, [], []
    for n in (5, 9, 17):
        T, Y = np.meshgrid(np.linspace(0, 1.0, n), np.linspace(0, 1, n))
        P = np.stack([R * np.cos(T), Y, R * np.sin(T)], -1)
        g = GridSurface(P)
        U, V = np.meshgrid((np.arange(n - 1) + 0.5) * g.h[0], (np.arange(n - 1) + 0.5) * g.h[1])
        r, ru, rv = g.evaluate(U, V)
        errs.append(np.abs(np.hypot(r[..., 0], r[..., 2]) - R).max())
        tangency.append(np.abs(np.einsum("...c,...c", ru, r * [1, 0, 1]) / (R * np.linalg.norm(ru, axis=-1))).max())
        Uk, Vk = np.meshgrid(np.arange(n) * g.h[0], np.arange(n) * g.h[1])
        assert np.allclose(g.evaluate(Uk, Vk)[0], P, rtol=0, atol=1e-12)
        assert np.allclose(g.evaluate(Uk, Vk)[2], [0, 1, 0], atol=1e-12)       # straight lines along y
    assert np.all(np.log2(np.array(errs[:-1]) / errs[1:]) > 3.8), errs
    assert np.all(np.log2(np.array(tangency[:-1]) / tangency[1:]) > 2.8), tangency


def test_grid_is_recovered_from_shuffled_quads_of_either_orientation():
    P, quads = roof_points(6, 4)
    rng = np.random.default_rng(3)
    shuffled = quads[rng.permutation(len(quads))]
    flip = rng.random(len(quads)) < 0.5                  # half the quads listed the other way round
    shuffled[flip] = shuffled[flip][:, ::-1]
    G = structured_from_quads(np.roll(shuffled, 1, axis=1))
    # the grid up to which corner starts it and which way u runs: one of the 8 symmetries
    ref = np.arange(24).reshape(4, 6)
    variants = [np.rot90(a, k) for a in (ref, ref.T) for k in range(4)]
    assert any(v.shape == G.shape and np.array_equal(v, G) for v in variants)
    # an L-shaped patch is not one structured grid
    with pytest.raises(ValueError, match="not one structured grid: 5 corner points"):
        structured_from_quads(np.delete(quads, [4], axis=0))


def _roof_grid_scene(tmp_path, points_file, divisions=(8, 8), **body_extra):
    raw = tomllib.loads((RUNS / "sze_3_8_hinged_roof.toml").read_text())
    body = raw["body"][0]
    for k in ("radius", "length", "axis", "angles", "axial"):
        del body[k]
    body.update({"surface": "grid", "points": str(points_file), "divisions": list(divisions), **body_extra})
    return raw


def _limit_loads(res):
    """The load maximum before the snap and the minimum after it (Sze §3.8), each from a
    parabola through the three increments around the extreme one (the increments of two
    runs need not sample the top alike)."""
    w, P = -res.history["W_C"], res.history["load_factor"]
    out = []
    for mask, pick in (((w < 15), np.argmax), (((w > 15) & (w < 25)), np.argmin)):
        idx = np.flatnonzero(mask)
        k = idx[pick(P[idx])]
        c = np.polyfit(w[k - 1:k + 2], P[k - 1:k + 2], 2)
        out.append(np.polyval(c, -c[1] / (2 * c[0])))
    return np.array(out)


def test_sze_roof_from_a_point_grid_matches_the_analytic_patch(tmp_path, petsc_options):
    """The roof's runs/ scene with its geometry as points: (a) the committed 9 x 9 point
    file of runs/sze_3_8_hinged_roof_grid.toml, as the mesh's own nodes; (b) a 5 x 5 grid
    resampled to the 8 x 8 mesh through its spline surface.  Limit loads against the
    analytic cylinder's (the issue asked for 0.5 %; the spline's slope error is O(h³): (a)
    measured 1.3e-7, asserted 4e-7; (b) measured 3.2e-6, asserted 1e-5)."""
    import ancf_petsc as api
    P, quads = roof_points()
    committed = meshio.read(RUNS / "data" / "sze_3_8_roof_points_9x9.vtu")
    assert np.allclose(committed.points, P, rtol=1e-11, atol=0)           # the file is the roof's points
    analytic = _limit_loads(api.run(api.Scene.from_toml(RUNS / "sze_3_8_hinged_roof.toml"), out=tmp_path / "a"))
    from_file = _limit_loads(api.run(api.Scene.from_toml(RUNS / "sze_3_8_hinged_roof_grid.toml"), out=tmp_path / "g"))
    assert np.all(np.abs(from_file / analytic - 1) < 4e-7), (from_file, analytic)
    P5, q5 = roof_points(5, 5)
    meshio.write(tmp_path / "roof5.vtu", meshio.Mesh(P5, [("quad", q5)]))
    coarse = _roof_grid_scene(tmp_path, tmp_path / "roof5.vtu")
    resampled = _limit_loads(api.run(api.Scene.from_dict(coarse, name="roof5.toml"), out=tmp_path / "r"))
    assert np.all(np.abs(resampled / analytic - 1) < 1e-5), (resampled, analytic)
    # the mesh nodes of (a) are the file's points
    model = build_model(api.Scene.from_toml(RUNS / "sze_3_8_hinged_roof_grid.toml").validated)
    assert np.allclose(model.X0_full[:, :3], committed.points, rtol=0, atol=1e-9)


def test_grid_errors_name_the_key(tmp_path):
    P, quads = roof_points(5, 5)
    meshio.write(tmp_path / "pts.vtu", meshio.Mesh(P, [("vertex", np.arange(25)[:, None])]))
    raw = _roof_grid_scene(tmp_path, tmp_path / "pts.vtu")
    with pytest.raises(ModelError, match=r"body\.roof\.points: .*pts\.vtu' has no quadrilateral cells; give the grid's "
                                         r"shape with grid_shape"):
        build_model(validate(raw, "t"), "t")
    raw["body"][0]["grid_shape"] = [5, 4]
    with pytest.raises(ModelError, match=r"body\.roof\.grid_shape = \[5, 4\]: 5 x 4 = 20 points, but .* holds 25"):
        build_model(validate(raw, "t"), "t")
    raw["body"][0]["grid_shape"] = [5, 5]                # bare points in grid order: accepted, and the
    X = build_model(validate(raw, "t"), "t").X0_full     # 8 x 8 mesh's even nodes are the 5 x 5 points
    assert np.allclose(X[:, :3].reshape(9, 9, 3)[::2, ::2], P.reshape(5, 5, 3), rtol=0, atol=1e-9)
    raw["body"][0]["periodic"] = "u"                     # an open roof does not close in u
    with pytest.raises(ModelError, match=r"body\.roof\.periodic = 'u': the two edges do not meet"):
        build_model(validate(raw, "t"), "t")
    del raw["body"][0]["periodic"]
    raw["body"][0]["points"] = str(tmp_path / "none.vtu")
    with pytest.raises(ModelError, match=r"body\.roof\.points: no file '.*none\.vtu'"):
        build_model(validate(raw, "t"), "t")
    raw["body"][0]["grid_shape"] = [5]
    with pytest.raises(SceneError, match=r"body\.roof\.grid_shape: must be a list of 2 integers .*the points along u and v"):
        validate(raw, "t")
    del raw["body"][0]["points"]
    raw["body"][0]["grid_shape"] = [5, 5]
    with pytest.raises(SceneError, match=r"body\.roof\.points: required for surface 'grid'"):
        validate(raw, "t")
    cyl = tomllib.loads((RUNS / "sze_3_8_hinged_roof.toml").read_text())
    cyl["body"][0]["points"] = "x.vtu"
    with pytest.raises(SceneError, match=r"body\.roof\.points: not a key of surface 'cylinder'"):
        validate(cyl, "t")


def test_a_closed_tube_from_a_point_grid_twists_like_the_analytic_tube(tmp_path, petsc_options):
    """A periodic grid (the seam's points repeated) gets the periodic spline: the tube of
    test_seams as points twists as the analytic cylinder does (same mesh) to 1e-4, the
    periodic spline's slope error at 16 points around (measured 2e-5)."""
    import ancf_petsc as api
    from test_seams import tube_scene
    nu, nv = 16, 8
    th, y = np.meshgrid(np.linspace(0, 2 * np.pi, nu + 1), np.linspace(0, 4.0, nv + 1))
    P = np.stack([np.cos(th), y, np.sin(th)], -1).reshape(-1, 3)
    P[np.arange(nv + 1) * (nu + 1) + nu] = P[np.arange(nv + 1) * (nu + 1)]     # the seam repeats exactly
    meshio.write(tmp_path / "tube.vtu", meshio.Mesh(P, [("vertex", np.arange(len(P))[:, None])]))
    analytic = tube_scene(nu, nv)
    grid = tube_scene(nu, nv)
    body = grid["body"][0]
    for k in ("radius", "length", "axis", "angles"):
        del body[k]
    body.update({"surface": "grid", "points": str(tmp_path / "tube.vtu"), "grid_shape": [nu + 1, nv + 1]})
    a = api.run(api.Scene.from_dict(analytic, name="a.toml"), out=tmp_path / "a")
    g = api.run(api.Scene.from_dict(grid, name="g.toml"), out=tmp_path / "g")
    ua = np.array([a.history[f"ut{j}"][-1] for j in range(nv + 1)])
    ug = np.array([g.history[f"ut{j}"][-1] for j in range(nv + 1)])
    assert np.allclose(ug[1:], ua[1:], rtol=1e-4, atol=0), ug / ua
