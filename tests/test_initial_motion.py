"""Initial motion of shells in dynamics (model._shell_velocities, GeneralizedAlpha.initialize):
a shell's own rigid motion, the motion of the rigid body it is jointed to carried to it, and
velocities made consistent with the joints before the first step."""
import json
import math
import re

import numpy as np
import pytest

from conftest import ROOT, read_history, run_cli

SPIN_UP = (ROOT / "docs" / "tutorials" / "spin_up.toml").read_text()
# the hub spinning at 10 rad/s, no moment, no numerical damping: the blade clamped to it
HUB = SPIN_UP.replace('[[load]]\ntype = "moment"\nbody = "hub"\nvalue = [0.0, 0.0, 40.0]\ntime_function = "ramp(0.5)"\n',
                      "").replace("position = [0.0, 0.0, 0.0]", "position = [0.0, 0.0, 0.0]\nangular_velocity = "
                                  "[0.0, 0.0, 10.0]", 1).replace("rho_inf = 0.9", "rho_inf = 1.0").replace(
    "t_end = 1.0", "t_end = 0.1") + """
[[probe]]
name = "kinetic"
at = ["hub", "blade"]
quantity = "energy_kinetic"

[[probe]]
name = "strain"
at = ["blade"]
quantity = "energy_strain"
"""
I_HUB = 0.5333333333
M_BLADE = 2700.0 * 0.005 * 2.0 * 0.2
I_BLADE = M_BLADE * ((2.0 ** 2 + 0.2 ** 2) / 12 + 1.2 ** 2)     # a 2 x 0.2 plate whose centre is 1.2 from the axis


def test_a_blade_clamped_to_a_spinning_hub_starts_with_it(tmp_path):
    """The hub starts at ω = 10 rad/s; the blade clamped to it takes the hub's rigid motion
    (carried by the joint).  The total energy stays ½ (I_hub + I_blade) ω² within 2.5e-4
    (seen 7.8e-5: the scheme's O(dt²) exchange with the blade's centrifugal stretch, which
    sets it ringing axially; a blade started at rest had 5 % of this energy), L_z = I ω
    within 1e-4 (seen 3.9e-5), the joints to round-off, and Newton takes 2.9 iterations a
    step (at most 3.5 here; the blade at rest took 11.4 and cut-backs)."""
    assert "angular_velocity" in HUB and 'type = "moment"' not in HUB
    (tmp_path / "hub.toml").write_text(HUB)
    run_cli(["run", tmp_path / "hub.toml", "--out", tmp_path / "o", "--quiet"])
    h = read_history(tmp_path / "o")
    info = json.loads((tmp_path / "o" / "run.json").read_text())
    inertia = I_HUB + I_BLADE
    energy = h["kinetic"] + h["strain"]
    assert np.abs(energy / (0.5 * inertia * 100.0) - 1).max() < 2.5e-4
    assert np.abs(h["L_z"] / (inertia * 10.0) - 1).max() < 1e-4
    assert h["constraints"].max() < 1e-12
    assert info["iterations"] / info["steps"] <= 3.5 and info["work"]["factorizations"] < 2 * info["steps"]


FREE = (ROOT / "runs" / "free_plate_spinning.toml").read_text()     # v = 1 m/s along x, ω = 2 rad/s about z


def test_a_shell_takes_its_own_initial_rigid_motion(tmp_path):
    """A free plate given v = 1 m/s along x and ω = 2 rad/s about z through its centre: the
    energy ½ m v² + ½ I ω² (I = m (a² + b²)/12) and, about the origin, L_z = I ω + (r_c × m v)_z = I ω
    (the centre is at the origin): the energy within 3e-6 (the consistent mass integrates
    the rigid motion's quadratic forms exactly; what remains is the scheme's exchange with
    the plate's centrifugal stretch and the rigid rotation's O(dt²): seen 1.1e-6), L_z within
    5e-6 (seen 1.9e-6: the scheme keeps angular momentum to O(dt²) only), and the linear
    momentum (probe momentum.*) m v exactly: the scheme's momentum balance is linear and no
    force acts (1e-12; its y part, of the spin about the centre, 1e-12 of m v)."""
    (tmp_path / "free.toml").write_text(FREE)
    run_cli(["run", tmp_path / "free.toml", "--out", tmp_path / "o", "--quiet"])
    h = read_history(tmp_path / "o")
    m = 1000.0 * 0.01 * 0.5
    inertia = m * (1.0 + 0.25) / 12
    energy = 0.5 * m * 1.0 + 0.5 * inertia * 4.0
    assert np.abs((h["kinetic"] + h["strain"]) / energy - 1).max() < 3e-6
    assert np.abs(h["Lz"] / (inertia * 2.0) - 1).max() < 5e-6
    assert np.abs(h["px"] / m - 1).max() < 1e-12 and np.abs(h["py"]).max() < 1e-12 * m


def test_velocities_that_break_a_joint_are_made_consistent(tmp_path):
    """The free plate pinned at a corner (a spherical joint to the ground) but given the
    uniform velocity: the start takes the least change of the kinetic energy that gives the
    corner no velocity (said in the log), the joint then holds to round-off, and the kinetic
    energy is below ½ m v² (a pinned corner cannot move: part of the motion is removed)."""
    text = FREE.replace("angular_velocity = [0.0, 0.0, 2.0]\n", "") + \
        '\n[[joint]]\ntype = "spherical"\nat = ["plate:node(0,0)"]\n\n[[probe]]\nname = "phi"\nat = ["plate"]\n' \
        'quantity = "constraint_residual"\n'
    (tmp_path / "pinned.toml").write_text(text)
    proc = run_cli(["run", tmp_path / "pinned.toml", "--out", tmp_path / "o"])
    assert re.search(r"the initial velocities were made consistent with the joints \(\|Φ_q q̇\| was 1;", proc.stdout)
    h = read_history(tmp_path / "o")
    assert h["phi"].max() < 1e-12
    m = 1000.0 * 0.01 * 0.5
    assert (h["kinetic"] + h["strain"])[0] < 0.5 * m * 1.0


def test_an_initial_motion_is_refused_in_statics(tmp_path):
    text = FREE.replace('type = "dynamic"\ndt = 1e-3\nt_end = 0.05\nrho_inf = 1.0', 'type = "static"')
    text = text.split('\n[[probe]]\nname = "Lz"')[0]
    (tmp_path / "s.toml").write_text(text)
    proc = run_cli(["check", tmp_path / "s.toml"], check=False)
    assert proc.returncode == 2 and "body.plate.velocity: an initial motion is for analysis.type = 'dynamic'" \
        in proc.stderr, proc.stderr
    assert math.isfinite(I_BLADE)


def test_history_row_0_and_field_step_0_are_the_start_with_its_velocity_field(tmp_path):
    """history.csv's row 0 is the start: step 0, time 0, no iterations, the kinetic energy
    of the given rigid motion (exact for the consistent mass: 1e-12) and its momentum m v;
    fields.h5 has the nodes' velocities ṙ beside the positions (fields.xdmf names them):
    at field step 0 v + ω × (r − c) at every node (1e-12), and step to step the integrator's
    own: at ρ∞ = 1 generalized-α is Newmark's average acceleration (γ = ½, β = ¼), for which
    x_{k+1} − x_k = dt (ẋ_k + ẋ_{k+1})/2 holds exactly (1e-9 of |ẋ|: round-off over dt; a
    central difference would not do, the plate's unresolved stretching rings step to step)."""
    import h5py
    (tmp_path / "free.toml").write_text(FREE)
    run_cli(["run", tmp_path / "free.toml", "--out", tmp_path / "o", "--quiet"])
    h = read_history(tmp_path / "o", start=True)
    m = 1000.0 * 0.01 * 0.5
    inertia = m * (1.0 + 0.25) / 12
    assert (h["step"][0], h["time"][0], h["iterations"][0]) == (0, 0.0, 0)
    assert abs(h["kinetic"][0] / (0.5 * m * 1.0 + 0.5 * inertia * 4.0) - 1) < 1e-12
    assert abs(h["px"][0] / m - 1) < 1e-12 and list(h["step"]) == list(range(51))
    with h5py.File(tmp_path / "o" / "fields.h5", "r") as f:
        position, velocity = f["position"][()], f["velocity"][()]
    assert position.shape == velocity.shape and position.shape[0] == 51
    r0 = position[0]
    rigid = np.array([1.0, 0.0, 0.0]) + np.cross([0.0, 0.0, 2.0], r0)
    assert np.abs(velocity[0] - rigid).max() < 1e-12
    dt = 1e-3
    newmark = (position[1:] - position[:-1]) / dt - 0.5 * (velocity[1:] + velocity[:-1])
    assert np.abs(newmark).max() < 1e-9 * np.abs(velocity).max()
    assert 'Attribute Name="velocity"' in (tmp_path / "o" / "fields.xdmf").read_text()


def _velocity_rows(columns):
    """The FREE plate's rigid start v + ω × r (c = 0) at its 5 x 3 nodes, as a velocity file."""
    v, w = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 2.0])
    lines = [", ".join(columns)]
    for j in range(3):
        for i in range(5):
            r = np.array([-0.5 + 0.25 * i, -0.25 + 0.25 * j, 0.0])
            row = [*r, *(v + np.cross(w, r))]
            if len(columns) == 12:                     # ṙ_u = ω × r_u, ṙ_v = ω × r_v (r_u = x, r_v = y)
                row += [*np.cross(w, [1.0, 0.0, 0.0]), *np.cross(w, [0.0, 1.0, 0.0])]
            lines.append(", ".join(repr(float(x)) for x in row))
    return "\n".join(lines) + "\n"


def test_an_initial_velocity_field_from_a_file_is_the_motion_it_lists(tmp_path):
    """body.velocity_file: a row per node at its reference position.  The free plate's rigid
    start written as a file, with the slopes' rates (12 columns) or without (6: ṙ_u, ṙ_v by
    differences along the node grid, exact for a velocity linear in x and y), runs as the
    same start given by velocity and angular_velocity: history.csv equal to 1e-12.  A file
    that misses a node is refused naming the node and how far the nearest row is."""
    from ancf_petsc.runner import run
    base = FREE.replace("velocity = [1.0, 0.0, 0.0]\nangular_velocity = [0.0, 0.0, 2.0]\nabout = [0.0, 0.0, 0.0]\n",
                        'velocity_file = "v.csv"\n')
    assert base != FREE
    (tmp_path / "rigid.toml").write_text(FREE)
    run(tmp_path / "rigid.toml", tmp_path / "rigid", quiet=True)
    reference = read_history(tmp_path / "rigid", start=True)
    for columns in (("x", "y", "z", "vx", "vy", "vz"),
                    ("x", "y", "z", "vx", "vy", "vz", "vux", "vuy", "vuz", "vvx", "vvy", "vvz")):
        folder = tmp_path / f"c{len(columns)}"
        folder.mkdir()
        (folder / "v.csv").write_text(_velocity_rows(columns))
        (folder / "file.toml").write_text(base)
        run(folder / "file.toml", folder / "out", quiet=True)
        h = read_history(folder / "out", start=True)
        for name in ("kinetic", "Lz", "px", "py", "strain"):
            assert np.abs(h[name] - reference[name]).max() <= 1e-12 * max(np.abs(reference[name]).max(), 1.0), name
    # the runs/ scene of a velocity file (the same field, written out) runs as the rigid start too
    run(ROOT / "runs" / "free_plate_velocity_file.toml", tmp_path / "runs_file", quiet=True)
    h = read_history(tmp_path / "runs_file", start=True)
    assert np.abs(h["kinetic"] - reference["kinetic"]).max() <= 1e-12 * np.abs(reference["kinetic"]).max()
    (tmp_path / "c6" / "v.csv").write_text("\n".join(_velocity_rows(("x", "y", "z", "vx", "vy", "vz"))
                                                     .splitlines()[:-1]) + "\n")
    proc = run_cli(["run", tmp_path / "c6" / "file.toml", "--out", tmp_path / "bad"], check=False)
    assert proc.returncode == 2 and re.search(r"file\.toml: body\.plate\.velocity_file: \S*v\.csv has no row at node "
                                              r"\(4, 2\) of body plate, reference "
                                              r"position \[0\.5, 0\.25, 0\.0\] \(the nearest row is 0\.25 away\)",
                                              proc.stderr), proc.stderr


def test_a_malformed_velocity_file_is_refused_naming_the_line(tmp_path):
    """The header must name one of the two column sets; each row that many finite numbers;
    not beside a rigid motion's keys; dynamics only."""
    import tomllib
    from ancf_petsc.io.scene import SceneError, validate
    raw = tomllib.loads(FREE.replace("velocity = [1.0, 0.0, 0.0]\nangular_velocity = [0.0, 0.0, 2.0]\n"
                                     "about = [0.0, 0.0, 0.0]\n", f'velocity_file = "{tmp_path / "v.csv"}"\n'))
    for text, message in (("x, y, z, u, v, w\n", r"line 1: the header must name the columns x, y, z, vx, vy, vz or"),
                          ("x, y, z, vx, vy, vz\n0, 0, 0, 1, nan, 0\n", r"line 2: '0, 0, 0, 1, nan, 0' is not 6 "
                                                                         r"finite numbers"),
                          ("x, y, z, vx, vy, vz\n", r"no rows after the header")):
        (tmp_path / "v.csv").write_text(text)
        with pytest.raises(SceneError, match=r"body\.plate\.velocity_file: .*" + message):
            validate(raw, "f.toml")
    (tmp_path / "v.csv").write_text(_velocity_rows(("x", "y", "z", "vx", "vy", "vz")))
    both = {**raw, "body": [{**raw["body"][0], "velocity": [1.0, 0.0, 0.0]}]}
    with pytest.raises(SceneError, match=r"body\.plate\.velocity_file: an initial velocity field from a file, or a "
                                         r"rigid motion"):
        validate(both, "f.toml")
    static = {**raw, "analysis": {"type": "static"}}
    with pytest.raises(SceneError, match=r"body\.plate\.velocity_file: an initial motion is for analysis.type"):
        validate(static, "f.toml")
