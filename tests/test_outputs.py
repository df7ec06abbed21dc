"""Result files: fields.h5 through PETSc's viewer, fields.xdmf pointing at it, run.json."""
import json
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from conftest import RUNS, read_history, run_cli


def resolve_hyperslab(item, folder):
    """Evaluate an XDMF HyperSlab DataItem (start/stride/count over an HDF dataset)."""
    sel, data = item.findall("DataItem")
    start, stride, count = np.array(sel.text.split(), int).reshape(3, -1)
    fname, path = data.text.strip().split(":")
    with h5py.File(folder / fname) as f:
        d = f[path][...]
    assert [int(v) for v in data.get("Dimensions").split()] == list(d.shape)
    idx = tuple(slice(s, s + c * st, st) for s, st, c in zip(start, stride, count))
    return d[idx].reshape([int(v) for v in item.get("Dimensions").split()])


def test_fields_and_xdmf_agree_with_history(tmp_path):
    proc = run_cli(["run", RUNS / "sze_3_1_end_shear.toml", "--out", tmp_path, "--quiet", "--set", "analysis.steps=4"])
    # --quiet: no progress lines, only the one that says where the results went
    assert proc.stdout.splitlines() == [f"done: 4 steps, {proc.stdout.split()[3]} Newton iterations, "
                                        f"{proc.stdout.split()[6]} s; results in {tmp_path}"], proc.stdout
    h = read_history(tmp_path, start=True)
    # row 0 is the start (the reference state at load factor 0): the curves start at the origin
    assert list(h["step"]) == [0, 1, 2, 3, 4] and h["load_factor"][0] == 0.0 and h["iterations"][0] == 0
    assert h["w_tip"][0] == 0.0
    root = ET.parse(tmp_path / "fields.xdmf").getroot()
    grids = root.find("Domain").find("Grid").findall("Grid")
    assert len(grids) == 5                                       # reference (row 0) + 4 steps
    conn = root.find("Domain").find("DataItem")
    assert conn.get("Name") == "connectivity"
    quads = np.array(conn.text.split(), int).reshape(-1, 4)
    assert quads.shape == (16, 4) and quads.max() == 33
    with h5py.File(tmp_path / "fields.h5") as f:
        pos, disp = f["position"][...], f["displacement"][...]
    assert pos.shape == (5, 34, 3)
    # the reference state is the flat strip; displacement = position - reference
    assert np.allclose(pos[0, :, 2], 0.0) and np.allclose(disp[0], 0.0)
    assert np.allclose(disp, pos - pos[0], atol=1e-14)
    for k, grid in enumerate(grids):
        geo = resolve_hyperslab(grid.find("Geometry").find("DataItem"), tmp_path)
        assert np.array_equal(geo, pos[k])
        assert float(grid.find("Time").get("Value")) == h["load_factor"][k]
    # tip probes (mean over the tip edge nodes 16 and 33) equal the stored field
    assert np.isclose(disp[-1, [16, 33], 2].mean(), h["w_tip"][-1], rtol=1e-12)
    info = json.loads((tmp_path / "run.json").read_text())
    for key in ("version", "scene", "options", "ranks", "wall_time_s", "timings_s", "steps", "iterations",
                "converged", "reason"):
        assert key in info
    t = info["timings_s"]
    assert t["assembly"] > 0 and t["linear_solve"] > 0 and t["output"] > 0 and t["setup"] > 0
    # a small symmetric static system on one rank: PETSc's own Cholesky (solvers/options.py)
    assert info["options"]["pc_factor_mat_solver_type"] == "petsc"


def test_command_line_petsc_option_overrides_scene(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text((RUNS / "sze_3_1_end_shear.toml").read_text() + '\n[petsc]\nksp_type = "gmres"\npc_type = "lu"\npc_factor_mat_solver_type = "petsc"\n')
    run_cli(["run", scene, "--out", tmp_path / "a", "--quiet", "--set", "analysis.steps=2",
             "-pc_factor_mat_solver_type", "mumps", "-ksp_type", "preonly"])
    opts = json.loads((tmp_path / "a" / "run.json").read_text())["options"]
    assert opts["pc_factor_mat_solver_type"] == "mumps" and opts["ksp_type"] == "preonly"
    run_cli(["run", scene, "--out", tmp_path / "b", "--quiet", "--set", "analysis.steps=2", "-ksp_rtol", "1e-12"])
    opts = json.loads((tmp_path / "b" / "run.json").read_text())["options"]
    assert opts["pc_factor_mat_solver_type"] == "petsc" and opts["ksp_type"] == "gmres"


def test_help_lists_subcommands():
    out = run_cli(["--help"]).stdout
    for word in ("run", "check", "plot", "PETSc"):
        assert word in out
    out = run_cli(["run", "--help"]).stdout
    for word in ("--out", "--set", "--quiet"):
        assert word in out


def test_check_every_surface(tmp_path):
    surfaces = {
        "cylinder": 'surface = "cylinder"\nradius = 2.0\nlength = 3.0\nangles = [0.0, 90.0]',
        "sphere": 'surface = "sphere"\nradius = 2.0\npolar = [30.0, 90.0]\nazimuth = [0.0, 90.0]',
        "annulus": 'surface = "annulus"\ninner_radius = 1.0\nouter_radius = 2.0\nangles = [0.0, 360.0]',
    }
    base = (RUNS / "sze_3_1_end_shear.toml").read_text()
    for name, geo in surfaces.items():
        scene = tmp_path / f"{name}.toml"
        scene.write_text(base.replace('surface = "rectangle"\nlengths = [10.0, 1.0]', geo))
        out = run_cli(["check", scene]).stdout
        assert "ok (306 coordinates, 16 elements, 18 constrained coordinates)" in out


def test_plastic_strain_fields(tmp_path):
    run_cli(["run", RUNS / "li2021_5_1_strip_plastic.toml", "--out", tmp_path, "--quiet"], ranks=2)
    h = read_history(tmp_path)
    root = ET.parse(tmp_path / "fields.xdmf").getroot()
    grids = root.find("Domain").find("Grid").findall("Grid")
    last = grids[-1]
    attrs = {a.get("Name"): a for a in last.findall("Attribute")}
    assert {"eps_p_max", *(f"eps_p_layer{k}" for k in range(7))} <= set(attrs)
    emax = resolve_hyperslab(attrs["eps_p_max"].find("DataItem"), tmp_path)
    layers = np.stack([resolve_hyperslab(attrs[f"eps_p_layer{k}"].find("DataItem"), tmp_path) for k in range(7)], 1)
    assert emax.shape == (30,) and np.array_equal(emax, layers.max(axis=1))
    assert np.isclose(emax.max(), h["eps_p_max"][-1], rtol=1e-14)
    # plasticity at the clamp, none near the driven tip (cells are in output order:
    # connectivity tells where each is)
    conn = np.array(root.find("Domain").find("DataItem").text.split(), int).reshape(-1, 4)
    root_cell = np.flatnonzero(conn[:, 0] == 0)[0]
    tip_cell = np.flatnonzero(conn[:, 1] == 30)[0]
    assert emax[root_cell] == emax.max() and emax[tip_cell] == 0.0
    # symmetric layers yield symmetrically (bending): outermost layers equal
    assert np.isclose(layers[root_cell, 0], layers[root_cell, 6], rtol=0.2)


def test_progress_lines_of_statics_and_arc_length(tmp_path):
    """One line per increment with the estimated time left; arc length also says how far
    the stop probe is from its start to the stop value (the roof: W_C from 0 to -30)."""
    import re
    proc = run_cli(["run", RUNS / "sze_3_8_hinged_roof.toml", "--out", tmp_path / "roof"])
    lines = [l for l in proc.stdout.splitlines() if l.startswith("increment ")]
    fractions = []
    for line in lines:
        m = re.search(r"W_C +([0-9.]+) % of the way  ETA +(\S+) s  W_C=(\S+)", line)
        assert m, line
        fractions.append(float(m.group(1)))
        assert abs(float(m.group(1)) - min(100 * -float(m.group(3)) / 30.0, 100.0)) < 0.06, line
    assert fractions[-1] == 100.0 and lines
    proc = run_cli(["run", RUNS / "sze_3_1_end_shear.toml", "--out", tmp_path / "sze"])
    steps = [l for l in proc.stdout.splitlines() if l.startswith("step ")]
    assert len(steps) == 20 and all(re.search(r"iterations +\d+  ETA +\S+ s  u_tip=", l) for l in steps)
    assert re.search(r"ETA +0\.0 s", steps[-1])


def test_export_to_vtu_reads_back_as_fields_h5(tmp_path):
    """`ancf-petsc export`: every stored state of the §5.5 cube with plastic arms as .vtu
    (shells as quadrilaterals, the rigid body as a hexahedron) and a .pvd with the times;
    meshio reads back exactly what fields.h5 holds."""
    import re
    import meshio
    out = tmp_path / "mb"
    run_cli(["run", RUNS / "li2021_5_5_multibody_plastic.toml", "--out", out, "--quiet",
             "--set", "analysis.t_end=0.002", "--set", "output.every=10"])
    proc = run_cli(["export", out, "--out", tmp_path / "vtu"])
    assert "files in" in proc.stdout
    pvd = (tmp_path / "vtu" / "fields.pvd").read_text()
    entries = re.findall(r'timestep="([^"]+)" part="0" file="([^"]+)"', pvd)
    with h5py.File(out / "fields.h5") as f:
        assert len(entries) == f["position"].shape[0] == 3            # reference, steps 10 and 20
        for k, (t, name) in enumerate(entries):
            mesh = meshio.read(tmp_path / "vtu" / name)
            shells, boxes = f["position"][k], f["rigid_position"][k]
            assert np.array_equal(mesh.points, np.concatenate([shells, boxes]))
            assert [c.type for c in mesh.cells] == ["quad", "hexahedron"]
            assert np.array_equal(mesh.point_data["displacement"],
                                  np.concatenate([f["displacement"][k], f["rigid_displacement"][k]]))
            assert np.array_equal(mesh.cell_data["eps_p_max"][0], f["eps_p_max"][k])
            assert np.array_equal(mesh.cell_data["eps_p_layer2"][0], f["eps_p_layers"][k][:, 2])
    assert float(entries[-1][0]) == pytest.approx(0.002)
    # named by the analysis step (the reference, steps 10 and 20 of dt = 1e-4), each with its
    # step and load factor in the collection and in states.csv
    assert [name for _, name in entries] == ["step00000.vtu", "step00010.vtu", "step00020.vtu"]
    assert re.findall(r'step="(\d+)" load_factor="[^"]+"', pvd) == ["0", "10", "20"]
    rows = (tmp_path / "vtu" / "states.csv").read_text().splitlines()
    assert rows[0] == "file,step,time,load_factor" and rows[2].startswith("step00010.vtu,10,")
    bad = run_cli(["export", out, "--format", "nosuch"], check=False)
    assert bad.returncode == 2 and "not a meshio file type" in bad.stderr


# ------------------------------------------------------------------ publication of fields.h5
def _killed_static_run(out, at_residual, sets):
    """Sze §3.1 (20 load steps, ~7 residuals a step) SIGKILLed at its residual number
    at_residual (test_trust.KILLER): inside a Newton iteration of a known step; returns the
    rows history.csv kept."""
    from test_trust import _killed_run
    _killed_run(RUNS / "sze_3_1_end_shear.toml", out, at_residual, sets)
    return len((out / "history.csv").read_text().splitlines()) - 1      # (row 0, the start, included)


def test_field_steps_wait_for_their_publication_and_a_kill_keeps_the_published_ones(tmp_path):
    """output.flush_interval = 0 publishes fields.h5 at every field step: a kill in step ~10
    leaves every finished step (and the reference state) in it, as history.csv has them, and
    fields.xdmf lists them all or all but the last.  With a publication far off (1e6 s) the
    field steps wait in memory: the same kill leaves no fields.h5 at all, while history.csv
    (written per step) holds the same rows; a run that ends publishes everything
    (test_cutback: also one that fails)."""
    every = tmp_path / "every"
    rows = _killed_static_run(every, 70, sets=["output.flush_interval=0"])
    assert rows >= 5
    with h5py.File(every / "fields.h5", "r") as f:
        pos = f["position"][()]
    assert pos.shape[0] == rows and np.isfinite(pos).all()         # field step 0 is row 0 (the start)
    listed = (every / "fields.xdmf").read_text().count("<Time ")
    assert listed in (pos.shape[0], pos.shape[0] - 1)
    h = read_history(every)
    # the last published step is the last history row: its tip deflection (u_z of the u = 1 edge)
    assert abs(pos[-1, -1, 2] - h["w_tip"][-1]) <= 1e-12 * abs(h["w_tip"][-1])
    late = tmp_path / "late"
    assert _killed_static_run(late, 70, sets=["output.flush_interval=1e6"]) == rows
    assert not (late / "fields.h5").exists() and not (late / "fields.xdmf").exists()
    done = tmp_path / "done"
    run_cli(["run", RUNS / "sze_3_1_end_shear.toml", "--out", done, "--quiet", "--set", "output.flush_interval=1e6"])
    with h5py.File(done / "fields.h5", "r") as f:
        assert f["position"].shape[0] == 21
    assert (done / "fields.xdmf").read_text().count("<Time ") == 21


def test_max_steps_previews_a_run_and_says_it_did_not_finish(tmp_path):
    """`--max-steps N`: the first N steps (exit 0), run.json says finished = false and why;
    0 or less is refused before anything runs."""
    run_cli(["run", RUNS / "sze_3_1_end_shear.toml", "--out", tmp_path / "a", "--quiet", "--max-steps", "3"])
    info = json.loads((tmp_path / "a" / "run.json").read_text())
    assert info["steps"] == 3 and info["finished"] is False
    h = read_history(tmp_path / "a")
    assert list(h["step"][-3:]) == [1, 2, 3]
    bad = run_cli(["run", RUNS / "sze_3_1_end_shear.toml", "--out", tmp_path / "b", "--max-steps", "0"], check=False)
    assert bad.returncode == 2 and "--max-steps must be at least 1" in bad.stderr
    assert not (tmp_path / "b").exists()


def test_export_of_an_arc_length_run_names_increments_and_carries_the_load_factor(tmp_path):
    """An arc-length run's time is its arc length: the exported files are named by increment
    and states.csv and the collection carry each one's load factor, the history's at that
    increment (to the digit: both are the same float)."""
    out = tmp_path / "roof"
    run_cli(["run", RUNS / "sze_3_8_hinged_roof.toml", "--out", out, "--quiet", "--set", "output.every=10"])
    run_cli(["export", out, "--out", tmp_path / "vtu"])
    h = read_history(out)
    rows = [r.split(",") for r in (tmp_path / "vtu" / "states.csv").read_text().splitlines()[1:]]
    assert [r[0] for r in rows[:3]] == ["step00000.vtu", "step00010.vtu", "step00020.vtu"]
    for name, step, t, lam in rows[1:]:
        k = int(step) - 1
        assert float(lam) == h["load_factor"][k] and float(t) == h["time"][k], name
