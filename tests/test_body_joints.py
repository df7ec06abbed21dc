"""The rigid bodies' joints beyond a revolute to the ground (constraints/joints.py, BodyJoint):
`revolute` between two bodies, `prismatic` (to the ground or a body), `distance` (a massless
rod), each against finite differences (Jacobian, Hessian, velocity term of the quadratic
equations) and a closed form: the slider–crank's kinematics and its revolution time, a
pendulum on a rod from 90°, a block sliding down a rail, a pendulum hinged to a held body."""
import math
import tomllib

import numpy as np
import pytest

from ancf_petsc.constraints.distributed import DistributedJoints
from ancf_petsc.constraints.joints import BodyJoint, joint_equations
from ancf_petsc.io.scene import SceneError, validate
from ancf_petsc.runner import run
from helpers import elliptic_k
from conftest import RUNS, read_history



# ---------------------------------------------------------------- the equations themselves
def _two_bodies():
    """Two bodies' natural coordinates in the reference (centres (0.3, 0, 0) and (1, 0.2, -0.1),
    axes along x, y, z), and a state moved and turned away from it."""
    X0 = np.concatenate([[0.3, 0.0, 0.0], np.eye(3).ravel(), [1.0, 0.2, -0.1], np.eye(3).ravel()])
    rng = np.random.default_rng(7)
    x = X0 + 0.2 * rng.standard_normal(24)
    return X0, x, np.arange(24).reshape(2, 12), rng


JOINTS = {
    "revolute to a body": BodyJoint("revolute", 0, 1, np.array([0.6, 0.1, 0.0]), np.array([0.0, 1.0, 1.0])),
    "prismatic to a body": BodyJoint("prismatic", 0, 1, np.array([0.6, 0.1, 0.0]), np.array([1.0, 0.0, 0.3])),
    "distance to a body": BodyJoint("distance", 0, 1, np.array([0.1, 0.0, 0.2]), to_point=np.array([1.2, 0.3, 0.0])),
    "distance to the ground": BodyJoint("distance", 1, None, np.array([1.0, 0.3, 0.0]),
                                        to_point=np.array([0.0, 0.0, 1.0])),
}


@pytest.mark.parametrize("name", list(JOINTS))
def test_the_quadratic_joint_equations_against_central_differences(name):
    """At a state away from the reference: Φ_q (the saddle point's rows) equals the central
    difference of Φ, Σλ∂²Φ (the iteration matrix's share, per body and between the bodies)
    equals that of Φ_qᵀλ, and the velocity term (Φ_q q̇)_q q̇ equals d²Φ(q + s q̇)/ds².  Φ is
    quadratic, so central differences are exact but for round-off: 1e-7 of the entries' size
    (h = 1e-5, entries O(1))."""
    from petsc4py import PETSc
    X0, x, dofs, rng = _two_bodies()
    eqs = joint_equations([], X0, np.zeros((0, 9), np.int64), [JOINTS[name]], dofs)
    assert eqs.quadratic_count >= 1
    joints = DistributedJoints(eqs, (0, 24), PETSc.COMM_SELF, dofs)
    assert np.allclose(joints.residual(X0), 0.0, atol=1e-14)         # the reference satisfies the joint
    m, h = joints.count, 1e-5

    def jacobian(state):
        rows, cols = joints.coo_entries(24)
        values = joints.coo_values(1.0, state)
        J = np.zeros((24 + m, 24 + m))
        np.add.at(J, (rows, cols), values)
        return J[24:, :24]

    J = jacobian(x)
    for c in range(24):
        e = np.zeros(24)
        e[c] = h
        fd = (joints.residual(x + e) - joints.residual(x - e)) / (2 * h)
        assert np.abs(J[:, c] - fd).max() < 1e-7, c
    lam = rng.standard_normal(m)
    H = np.zeros((24, 24))
    per_body = joints.hessian_values(lam)
    H[:12, :12], H[12:, 12:] = per_body[0], per_body[1]
    for (a, b), blocks in zip(joints.pairs, joints.pair_hessian_values(lam)):
        H[12 * a:12 * a + 12, 12 * b:12 * b + 12] += blocks[0]
        H[12 * b:12 * b + 12, 12 * a:12 * a + 12] += blocks[1]

    def force(state):
        f = np.zeros(24)
        joints.add_force(f, lam, x_owned=state)
        return f

    for c in range(24):
        e = np.zeros(24)
        e[c] = h
        fd = (force(x + e) - force(x - e)) / (2 * h)
        # the normality equations' Hessian is in per_body too: compare the whole of it
        assert np.abs(H[:, c] - fd).max() < 1e-7, c
    v = rng.standard_normal(24)
    fd2 = (joints.residual(x + h * v) - 2 * joints.residual(x) + joints.residual(x - h * v)) / h ** 2
    assert np.abs(joints.velocity_term(x, v) - fd2).max() < 1e-4 * max(1.0, np.abs(fd2).max())


# ---------------------------------------------------------------- the slider–crank
SLIDER_CRANK_FILE = RUNS / "slider_crank.toml"
SLIDER_CRANK = SLIDER_CRANK_FILE.read_text()
_CRANK_SCENE = tomllib.loads(SLIDER_CRANK)
_CRANK, _SLIDER = _CRANK_SCENE["body"]
CRANK_R = _CRANK_SCENE["joint"][2]["point"][0]                                 # the rod's end on the crank
ROD_L = _CRANK_SCENE["joint"][2]["to_point"][0] - CRANK_R
CRANK_M, CRANK_IZ, SLIDER_M = _CRANK["mass"], _CRANK["inertia"][2][2], _SLIDER["mass"]
OMEGA0 = _CRANK["angular_velocity"][2]
assert _CRANK["position"][0] == CRANK_R / 2 and _CRANK["velocity"][1] == OMEGA0 * CRANK_R / 2


def _slider_position(theta):
    return CRANK_R * np.cos(theta) + np.sqrt(ROD_L ** 2 - (CRANK_R * np.sin(theta)) ** 2)


def _revolution_time():
    """No load: the energy ½ M(θ) θ̇² = ½ I_O ω0² holds, M(θ) = I_O + m_s x'(θ)² (the rod is
    massless, the slider does not turn), so one turn takes T = ∫₀^2π √(M(θ) / (I_O ω0²)) dθ:
    the trapezoidal rule on 4096 points, exact to round-off for a smooth periodic integrand."""
    theta = np.linspace(0.0, 2 * math.pi, 4096, endpoint=False)
    s = CRANK_R * np.sin(theta)
    dx = -CRANK_R * np.sin(theta) - CRANK_R * s * np.cos(theta) / np.sqrt(ROD_L ** 2 - s * s)
    i_o = CRANK_IZ + CRANK_M * (CRANK_R / 2) ** 2
    return float(np.mean(np.sqrt((i_o + SLIDER_M * dx * dx) / (i_o * OMEGA0 ** 2)))) * 2 * math.pi


@pytest.fixture(scope="module")
def slider_crank(tmp_path_factory):
    folder = tmp_path_factory.mktemp("crank")
    (folder / "crank.toml").write_text(SLIDER_CRANK)
    run(folder / "crank.toml", folder / "out", quiet=True)
    return read_history(folder / "out")


def test_a_slider_crank_follows_its_closed_form_kinematics(slider_crank):
    """Revolute (crank to the ground), prismatic (slider to the ground), distance (the rod
    between them): at every step the slider is at x = r cos θ + √(l² − r² sin² θ) of the
    crank's angle (θ from its centre) to 1e-9 of l (the constraints hold to the Newton
    tolerance, index 3: no drift), it stays on its rail (y = 0) and does not turn."""
    h = slider_crank
    theta = np.arctan2(h["cy"], h["cx"])
    assert np.abs(h["sx"] - _slider_position(theta)).max() < 1e-9 * ROD_L
    assert np.abs(h["sy"]).max() < 1e-12 and np.abs(h["spin"]).max() < 1e-9
    assert h["phi"].max() < 1e-10


def test_a_slider_crank_turns_in_the_time_its_energy_integral_gives(slider_crank):
    """Started at the dead centre (θ = 0, where the slider's x'(θ) = 0: the given start, the
    crank turning at ω0 about the pivot and the slider at rest, is consistent), unloaded:
    the first full turn takes T = ∫ √(M(θ)/(I_O ω0²)) dθ within 1e-4 (seen 3.4e-6: second
    order, examples/slider_crank_time_step.py), and the kinetic energy stays within 4e-5 of
    ½ I_O ω0² over the 2500 steps (seen 1.8e-5, the same over 10⁴ steps: the scheme's bounded
    O(dt²) exchange with the slider; ρ∞ = 0.95 damps the turn itself by O((ω dt)³), nothing
    here)."""
    h = slider_crank
    turned = np.unwrap(np.arctan2(h["cy"], h["cx"]))
    k = int(np.argmax(turned >= 2 * math.pi))
    assert k > 0, "the crank did not complete a turn"
    t = h["time"]
    crossing = t[k - 1] + (t[k] - t[k - 1]) * (2 * math.pi - turned[k - 1]) / (turned[k] - turned[k - 1])
    assert crossing == pytest.approx(_revolution_time(), rel=1e-4)
    i_o = CRANK_IZ + CRANK_M * (CRANK_R / 2) ** 2
    assert np.abs(h["kinetic"] / (0.5 * i_o * OMEGA0 ** 2) - 1.0).max() < 4e-5


def test_rho_inf_1_on_rigid_bodies_finishes_with_a_warning(tmp_path):
    """At ρ∞ = 1 the index-3 constraint modes are undamped: the same slider-crank holds its
    energy to 2e-5 for about 2000 steps and then it grows without bound (measured: ×10⁷ by
    step 5000, with cut-backs): a run at ρ∞ = 1 with rigid bodies says so where it ends
    (run.json's reason, the summary line), whatever its length."""
    import json
    (tmp_path / "c.toml").write_text(SLIDER_CRANK.replace("rho_inf = 0.95", "rho_inf = 1.0"))
    run(tmp_path / "c.toml", tmp_path / "out", quiet=True, overrides=["analysis.t_end=0.01"])
    reason = json.loads((tmp_path / "out" / "run.json").read_text())["reason"]
    assert reason.startswith("reached the end of the analysis; warning: rho_inf = 1 leaves the rigid bodies' "
                             "constraint modes undamped")


# ---------------------------------------------------------------- closed forms of one joint
BOB = """
[[body]]
name = "base"
type = "rigid"
mass = 5.0
inertia = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
position = [0.0, 0.0, 0.0]

[[body]]
name = "bob"
type = "rigid"
mass = 2.0
inertia = [[{I!r}, 0, 0], [0, {I!r}, 0], [0, 0, {I!r}]]
position = {position}

{joint}

[[fix]]
at = ["base"]

[[load]]
type = "gravity"
value = {gravity}

[analysis]
type = "dynamic"
dt = {dt!r}
t_end = {t_end!r}
rho_inf = 0.95
tolerance = 1e-10

[output]
every = 100000

[[probe]]
name = "x"
at = ["bob"]
quantity = "r.x"

[[probe]]
name = "z"
at = ["bob"]
quantity = "r.z"

[[probe]]
name = "spin"
at = ["bob"]
quantity = "omega.y"

[[probe]]
name = "phi"
quantity = "constraint_residual"
"""
G = 9.81


def _bob(tmp_path, joint, position="[0.5, 0.0, 0.0]", gravity="[0.0, 0.0, -9.81]", I=1e-3, dt=1e-3, t_end=0.45):
    (tmp_path / "bob.toml").write_text(BOB.format(joint=joint, position=position, gravity=gravity, I=I, dt=dt,
                                                  t_end=t_end))
    run(tmp_path / "bob.toml", tmp_path / "out", quiet=True)
    return read_history(tmp_path / "out")


def _quarter_crossing(h):
    t, x = h["time"], h["x"]
    k = int(np.argmax(x <= 0.0))
    assert k > 0, "the pendulum did not swing under its pivot"
    return t[k - 1] + (t[k] - t[k - 1]) * x[k - 1] / (x[k - 1] - x[k])


@pytest.mark.parametrize("to", ["ground", "base"])
def test_a_bob_on_a_rod_from_90_degrees_keeps_the_simple_pendulum_period(tmp_path, to):
    """A 2 kg body on a massless rod of length d = 0.5 from a fixed point (the ground, or a
    point of a held rigid body), the rod on the body's centre (so its turning is not driven):
    released horizontal it passes under the pivot at the quarter period √(d/g) K(sin 45°)
    within 1e-4 (dt = 1e-3 is 1/480 of the swing; seen about 1e-6), and it does not turn."""
    d = 0.5
    h = _bob(tmp_path, f'[[joint]]\ntype = "distance"\nbody = "bob"\npoint = [0.5, 0.0, 0.0]\nto = "{to}"\n'
                       'to_point = [0.0, 0.0, 0.0]')
    quarter = math.sqrt(d / G) * elliptic_k(math.sqrt(0.5))
    assert _quarter_crossing(h) == pytest.approx(quarter, rel=1e-4)
    assert np.abs(h["spin"]).max() < 1e-8 and h["phi"].max() < 1e-10


def test_a_pendulum_hinged_to_a_held_body_swings_as_one_hinged_to_the_ground(tmp_path):
    """A revolute joint between two bodies (the alignment of their axes: two bilinear
    equations), the first held in place: the compound pendulum's quarter period
    √(I_p/(m g d)) K(sin 45°) within 1e-4, as the revolute to the ground gives
    (tests/test_revolute.py)."""
    d, m, i_c = 0.5, 2.0, 0.02
    h = _bob(tmp_path, '[[joint]]\ntype = "revolute"\nbody = "bob"\nto = "base"\npoint = [0.0, 0.0, 0.0]\n'
                       'axis = [0.0, 1.0, 0.0]', I=i_c)
    quarter = math.sqrt((i_c + m * d * d) / (m * G * d)) * elliptic_k(math.sqrt(0.5))
    assert _quarter_crossing(h) == pytest.approx(quarter, rel=1e-4)
    assert h["phi"].max() < 1e-10


@pytest.mark.parametrize("to", ["ground", "base"])
def test_a_block_slides_down_a_rail_as_gravity_along_it_says(tmp_path, to):
    """A prismatic joint on a rail at 30° to the horizontal: the block slides with the
    acceleration g sin 30° along the rail, s = ½ g sin 30° t² (generalized-α is exact for a
    constant acceleration but for the start's O(dt) transient at ρ∞ < 1: 1e-6 of s), stays
    on the rail and does not turn (gravity has no moment about the centre)."""
    alpha = math.radians(30.0)
    axis = [math.cos(alpha), 0.0, math.sin(alpha)]
    h = _bob(tmp_path, f'[[joint]]\ntype = "prismatic"\nbody = "bob"\nto = "{to}"\npoint = [0.5, 0.0, 0.0]\n'
                       f'axis = {axis!r}', t_end=0.3)
    t = h["time"]
    s = np.hypot(h["x"] - 0.5, h["z"])
    assert s[-1] == pytest.approx(0.5 * G * math.sin(alpha) * t[-1] ** 2, rel=1e-6)
    # across the rail: the offset from the line through the start along the axis
    across = (h["x"] - 0.5) * axis[2] - h["z"] * axis[0]
    assert np.abs(across).max() < 1e-10 and np.abs(h["spin"]).max() < 1e-9 and h["phi"].max() < 1e-10


# ---------------------------------------------------------------- refusals
def _scene_with(joint):
    return {"body": [{"name": "a", "type": "rigid", "mass": 1.0, "inertia": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]},
                     {"name": "b", "type": "rigid", "mass": 1.0, "inertia": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                      "position": [1.0, 0.0, 0.0]}],
            "joint": [joint], "analysis": {"type": "dynamic", "dt": 1e-3, "t_end": 1e-2}}


@pytest.mark.parametrize("joint,message", [
    ({"type": "distance", "body": "a", "point": [0, 0, 0], "to": "b", "to_point": [0, 0, 0]},
     r"joint\[0\]\.to_point: the rod's ends coincide"),
    ({"type": "distance", "body": "a", "point": [0, 0, 0], "to": "b", "to_point": [1, 0, 0], "axis": [1, 0, 0]},
     r"joint\[0\]\.axis: a distance joint .* has no axis"),
    ({"type": "prismatic", "body": "a", "point": [0, 0, 0], "to": "a", "axis": [1, 0, 0]},
     r"joint\[0\]\.to: 'a' joined to itself"),
    ({"type": "revolute", "body": "a", "point": [0, 0, 0], "to": "c", "axis": [1, 0, 0]},
     r"joint\[0\]\.to: must be 'ground' or a rigid body's name \(one of a, b\)"),
    ({"type": "revolute", "body": "a", "point": [0, 0, 0], "axis": [1, 0, 0], "to_point": [1, 0, 0]},
     r"joint\[0\]\.to_point: only for type = 'distance'"),
    ({"type": "spherical", "at": ["a"], "point": [0, 0, 0]},
     r"joint\[0\]\.point: only for the rigid bodies' joints"),
])
def test_a_malformed_body_joint_is_refused_naming_the_key(joint, message):
    with pytest.raises(SceneError, match=message):
        validate(_scene_with(joint), "j.toml")


def test_the_slider_crank_on_two_ranks_is_the_one_on_one(tmp_path):
    """The bodies' coordinates and the quadratic equations live on the last rank, the other
    rank holds none: the same path to 1e-12 (seen: equal) over 100 steps."""
    from conftest import run_cli
    (tmp_path / "c.toml").write_text(SLIDER_CRANK)
    run(tmp_path / "c.toml", tmp_path / "one", quiet=True, overrides=["analysis.t_end=0.1"])
    run_cli(["run", tmp_path / "c.toml", "--out", tmp_path / "two", "--quiet", "--set", "analysis.t_end=0.1"],
            ranks=2)
    one, two = read_history(tmp_path / "one"), read_history(tmp_path / "two")
    for name in ("cx", "cy", "sx", "kinetic"):
        assert np.abs(one[name] - two[name]).max() < 1e-12, name
