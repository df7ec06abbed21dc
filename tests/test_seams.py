"""Closed and joined surfaces (geometry/seams.py): periodic seams and bodies joined along
an edge are merged nodes, checked against symmetry and against the thin-tube closed form."""
import numpy as np
import pytest

from ancf_petsc.io.scene import SceneError, validate
from ancf_petsc.model import ModelError, build_model

# the §5.2 cylinder (Li et al.; R = 300, L = 600, h = 3, E = 3000, ν = 0.3)
R, L, H = 300.0, 600.0, 3.0
MATERIALS = {"el": {"model": "elastic", "E": 3000.0, "nu": 0.3},
             "j2": {"model": "j2", "E": 3000.0, "nu": 0.3, "yield_stress": 24.3, "hardening": 300.0}}
# both runs solve the same discrete equations (see the test), so they are converged far
# below the scene's 1e-6: the comparison then measures the seams, not Newton's stopping point
TIGHT = {"snes_rtol": 1e-12, "snes_atol": 1e-9}


def _shell(name, angles, axial, divisions, material, **extra):
    return {"name": name, "type": "shell", "surface": "cylinder", "radius": R, "axis": "y", "length": L,
            "angles": angles, "axial": axial, "divisions": divisions, "thickness": H, "material": material,
            "thickness_points": 5 if material == "j2" else 0, **extra}


def octant_scene(P, material, steps=1, n=4):
    """runs/li2021_5_2_pinched_cylinder.toml's octant (its symmetry conditions), statics."""
    return {
        "body": [_shell("cyl", [0.0, 90.0], [0.0, 300.0], [n, n], material)],
        "material": MATERIALS,
        "fix": [{"at": ["cyl:v=0"], "coords": ["r.x", "r.z", "r_u.x", "r_u.z"]},
                {"at": ["cyl:v=1"], "coords": ["r.y", "r_u.y", "r_v.x", "r_v.z"]},
                {"at": ["cyl:u=0"], "coords": ["r.z", "r_v.z", "r_u.x", "r_u.y"]},
                {"at": ["cyl:u=1"], "coords": ["r.x", "r_v.x", "r_u.y", "r_u.z"]}],
        "load": [{"type": "force", "at": ["cyl:node(-1,-1)"], "value": [0.0, 0.0, -P / 4]}],
        "analysis": {"type": "static", "steps": steps},
        "petsc": TIGHT,
        "probe": [{"name": "w", "at": ["cyl:node(-1,-1)"], "quantity": "u.z"},
                  {"name": "eps_p_max", "at": ["cyl"], "quantity": "eps_p_max"}],
    }


def full_scene(P, material, steps=1, n=4, halves=False):
    """The whole cylinder, no symmetry planes: the angle closes (periodic u), or two half
    cylinders joined by two seams; diaphragms at both ends; the two pinching loads P at
    angles 90 and 270 degrees, mid-length; the axial rigid translation held at one node of
    the mid-length ring (where symmetry makes u_y zero anyway)."""
    nu, nv = 4 * n, 2 * n
    if halves:
        bodies = [_shell("a", [0.0, 180.0], [0.0, L], [nu // 2, nv], material),
                  _shell("b", [180.0, 360.0], [0.0, L], [nu // 2, nv], material)]
        seams = [{"edges": ["a:u=1", "b:u=0"]}, {"edges": ["b:u=1", "a:u=0"]}]
        top, bottom, held = f"a:node({n},{n})", f"b:node({n},{n})", f"a:node(0,{n})"
    else:
        bodies = [_shell("cyl", [0.0, 360.0], [0.0, L], [nu, nv], material, periodic="u")]
        seams = []
        top, bottom, held = f"cyl:node({n},{n})", f"cyl:node({3 * n},{n})", f"cyl:node(0,{n})"
    names = [b["name"] for b in bodies]
    ends = [f"{b}:v={s}" for b in names for s in (0, 1)]
    scene = {
        "body": bodies,
        "material": MATERIALS,
        "fix": [{"at": ends, "coords": ["r.x", "r.z", "r_u.x", "r_u.z"]},
                {"at": [held], "coords": ["r.y"]}],
        "load": [{"type": "force", "at": [top], "value": [0.0, 0.0, -P]},
                 {"type": "force", "at": [bottom], "value": [0.0, 0.0, P]}],
        "analysis": {"type": "static", "steps": steps},
        "petsc": TIGHT,
        "probe": [{"name": "w", "at": [top], "quantity": "u.z"},
                  {"name": "eps_p_max", "at": names, "quantity": "eps_p_max"}],
    }
    if seams:
        scene["seam"] = seams
    return scene


def _run(api, scene, out):
    return api.run(api.Scene.from_dict(scene, name="seams.toml"), out=out, quiet=True)


@pytest.fixture
def api():
    import ancf_petsc
    return ancf_petsc


def test_full_cylinder_is_four_octants(tmp_path, api, petsc_options):
    """The full pinched cylinder (periodic angle, no symmetry planes) and the octant with the
    scene's symmetry conditions are the same discrete problem on the symmetric deformations
    (the same elements; the octant's held coordinates are those symmetry makes zero), so at
    the octant's load P/4 the full cylinder under P deflects the same.  Elastic at a small
    load (w/h ≈ 0.3), and J2 in four steps into yield (eps_p 2e-3).  The match is to Newton's tolerance
    (1e-12 relative residual): 1e-8 relative allows the condition number (~1e4 here)."""
    for material, P, steps in (("el", 2.0, 1), ("j2", 400.0, 4)):
        octant = _run(api, octant_scene(P, material, steps), tmp_path / f"oct_{material}")
        full = _run(api, full_scene(P, material, steps), tmp_path / f"full_{material}")
        w_oct, w_full = octant.history["w"], full.history["w"]
        assert np.allclose(w_full, w_oct, rtol=1e-8, atol=0), (material, w_full, w_oct)
        if material == "j2":
            assert octant.history["eps_p_max"][-1] > 0.0        # the plastic step did yield
            assert np.allclose(full.history["eps_p_max"], octant.history["eps_p_max"], rtol=1e-6, atol=1e-12)
        # the merged seam: the full cylinder has 16 x 9 nodes' coordinates, not 17 x 9
        model = build_model(validate(full_scene(P, material), "t"))
        assert model.ndofs == 9 * (16 * 9)
        # both sides of the seam show the same displacement in fields.h5
        u = full.field("displacement", step=steps)
        grid = u.reshape(9, 17, 3)
        assert np.array_equal(grid[:, 0], grid[:, -1])


def test_two_halves_joined_by_seams_are_the_closed_cylinder_on_two_ranks(tmp_path, api, petsc_options):
    """Two half cylinders joined along both common edges ([[seam]]) are the periodic
    cylinder's mesh with the nodes numbered otherwise: the same equations, so the same
    plastic path to round-off (measured 4e-14).  Run on 2 ranks, where each half is one
    rank's and the second seam's nodes are owned by the other rank (fields.h5 gathers them)."""
    closed = _run(api, full_scene(400.0, "j2", 4), tmp_path / "closed")
    script = tmp_path / "halves.py"
    script.write_text("import sys\nsys.path.insert(0, 'tests')\nimport ancf_petsc as api\nimport test_seams as T\n"
                      "api.run(api.Scene.from_dict(T.full_scene(400.0, 'j2', 4, halves=True), name='h.toml'), "
                      "out=sys.argv[1], quiet=True)\n")
    from conftest import run_python
    run_python([script, tmp_path / "halves"], ranks=2)
    halves = api.Results(tmp_path / "halves")
    assert halves.info["ranks"] == 2
    for name in ("w", "eps_p_max"):
        assert np.allclose(halves.history[name], closed.history[name], rtol=1e-10, atol=1e-14), name
    # node order: closed (17 x 9 grid) vs a (9 x 9) then b (9 x 9); the seam's copies agree
    u_closed = closed.field("displacement", step=4).reshape(9, 17, 3)
    u = halves.field("displacement", step=4)
    a, b = u[:81].reshape(9, 9, 3), u[81:].reshape(9, 9, 3)
    assert np.allclose(a, u_closed[:, :9], rtol=0, atol=1e-10 * np.abs(u_closed).max())
    assert np.allclose(b, u_closed[:, 8:], rtol=0, atol=1e-10 * np.abs(u_closed).max())
    assert np.array_equal(a[:, -1], b[:, 0]) and np.array_equal(b[:, -1], a[:, 0])


def tube_scene(nu=16, nv=8, radius=1.0, length=4.0, h=0.01, E=1000.0, torque=1e-4):
    """A closed tube (periodic angle) along y, its end v = 0 held (r and r_u: the edge ring
    cannot move; its normal rotation is left free, as torsion of a circular tube bends
    nothing), the end v = 1 twisted by the torque T as tangential forces T / (n R) at its n
    nodes; probes: u.z at the angle-0 node of every ring (there the tangent is +z)."""
    angles = np.arange(nu) * 2 * np.pi / nu
    f = torque / (nu * radius)
    return {
        "body": [{"name": "t", "type": "shell", "surface": "cylinder", "radius": radius, "axis": "y",
                  "length": length, "angles": [0.0, 360.0], "periodic": ["u"], "divisions": [nu, nv],
                  "thickness": h, "material": "m"}],
        "material": {"m": {"model": "elastic", "E": E, "nu": 0.3}},
        "fix": [{"at": ["t:v=0"], "coords": ["r", "r_u"]}],
        "load": [{"type": "force", "at": [f"t:node({i},-1)"], "value": [-np.sin(a) * f, 0.0, np.cos(a) * f]}
                 for i, a in enumerate(angles)],
        "analysis": {"type": "static", "steps": 1},
        "petsc": {"snes_rtol": 1e-12},
        "probe": [{"name": f"ut{j}", "at": [f"t:node(0,{j})"], "quantity": "u.z"} for j in range(nv + 1)],
    }


def test_tube_torsion_matches_the_thin_tube_formula(tmp_path, api, petsc_options):
    """A clamped closed tube under end torque twists at φ' = T / (G J), J = 2π R³ h (thin
    tube).  Measured over the held half of the tube, where the end forces' local
    disturbance has decayed (Saint-Venant; the loaded end's last elements are 2-10 % off,
    point forces not being the uniform shear flow).  Error budget: the thin-tube J differs
    from the exact annulus' 2π R³ h (1 + h²/4R²) by 2.5e-5 at h/R = 0.01; the cubic
    interpolation of the circle on 22.5° elements measured +6.5e-5 (32 elements around:
    -2.7e-5): 3e-4 bounds both.  A seam left open would twist 3 R²/h² = 3e4 times more
    (open-section torsion, J = 2π R h³ / 3)."""
    R, Lt, h, E, T = 1.0, 4.0, 0.01, 1000.0, 1e-4
    res = _run(api, tube_scene(radius=R, length=Lt, h=h, E=E, torque=T), tmp_path / "tube")
    G, J = E / (2 * 1.3), 2 * np.pi * R**3 * h
    rate = T / (G * J)
    ut = np.array([res.history[f"ut{j}"][-1] for j in range(9)])
    y = np.linspace(0.0, Lt, 9)
    measured = (ut[4] - ut[0]) / (y[4] - y[0]) / R          # rings 0..4: the held half
    assert abs(measured / rate - 1.0) < 3e-4, measured / rate
    per_element = np.diff(ut[:5]) / np.diff(y[:5]) / R / rate
    assert np.all(np.abs(per_element - 1.0) < 5e-4), per_element     # uniform twist, not an average


def test_seam_errors_name_the_cause():
    # a periodic direction that does not close
    open_cyl = full_scene(1.0, "el")
    open_cyl["body"][0]["angles"] = [0.0, 270.0]
    with pytest.raises(ModelError, match=r"t: body\.cyl\.periodic = 'u': the two edges do not meet: nodes 0 and 16 "
                                         r"are 424 apart"):
        build_model(validate(open_cyl, "t"), "t")
    axial = full_scene(1.0, "el")
    axial["body"][0]["periodic"] = ["u", "v"]
    with pytest.raises(ModelError, match=r"body\.cyl\.periodic = 'v': the two edges do not meet"):
        build_model(validate(axial, "t"), "t")
    # edges that meet with different parameterisations: a plate against a cylinder's edge
    joined = {"body": [_shell("c", [0.0, 90.0], [0.0, L], [4, 4], "el"),
                       {"name": "p", "type": "shell", "surface": "rectangle", "lengths": [100.0, L],
                        "origin": [R - 100.0, 0.0, 0.0], "divisions": [4, 4], "thickness": H, "material": "el"}],
              "material": MATERIALS, "seam": [{"edges": ["c:u=0", "p:u=1"]}], "analysis": {"type": "static"}}
    with pytest.raises(ModelError, match=r"seam\[0\]\.edges: the edges meet but the parameterisations do not agree "
                                         r"there: r_u is \[0\.0, 0\.0, 300\.0\] on one side and \[1\.0, 0\.0, 0\.0\]"):
        build_model(validate(joined, "t"), "t")
    joined["body"][1]["divisions"] = [4, 5]
    with pytest.raises(ModelError, match=r"seam\[0\]\.edges: 'c:u=0' has 5 nodes and 'p:u=1' 6"):
        build_model(validate(joined, "t"), "t")
    joined["seam"] = [{"edges": ["c:u=0", "p:node(0,0)"]}]
    with pytest.raises(ModelError, match=r"'p:node\(0,0\)' is not an edge of a shell body"):
        build_model(validate(joined, "t"), "t")
    # scene-level checks
    for seam, message in (({"edges": ["c:u=0"]}, r"seam\[0\]\.edges: two edge selectors"),
                          ({"edges": ["c:u=0", "q:u=1"]}, r"seam\[0\]\.edges: 'q:u=1': seams join edges of shell"),
                          ({"edge": ["c:u=0", "p:u=1"]}, r"seam\[0\]\.edge")):
        joined["seam"] = [seam]
        with pytest.raises(SceneError, match=message):
            validate(joined, "t")
    joined["seam"] = []
    joined["body"][0]["periodic"] = "w"
    with pytest.raises(SceneError, match=r"body\.c\.periodic: the directions in which the surface closes"):
        validate(joined, "t")
