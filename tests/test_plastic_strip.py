"""Layered J2 shells: tangent with active plasticity, uniaxial tension, the paper's §5.1."""
import numpy as np
import petsc4py
import pytest

petsc4py.init([])
from petsc4py import PETSc  # noqa: E402

from conftest import RUNS, read_history, reference_table, run_cli  # noqa: E402
from helpers import assembled_force, assembled_tangent, central_difference_jacobian, serial_block  # noqa: E402
from ancf_petsc.io.scene import validate  # noqa: E402

J2 = {"model": "j2", "E": 1.2e7, "nu": 0.3, "yield_stress": 2.4e4, "hardening": 1.2e4}


@pytest.mark.parametrize("method", ["exact", "gerstmayr"])
@pytest.mark.parametrize("surface", ["flat", "cylinder"])
def test_element_jacobian_with_active_plasticity(method, surface):
    body = ({"surface": "rectangle", "lengths": [1.0, 0.5], "divisions": [2, 1]} if surface == "flat" else
            {"surface": "cylinder", "radius": 1.0, "length": 0.5, "angles": [0.0, 60.0], "divisions": [2, 1]})
    scene = validate({"body": [{"name": "s", "thickness": 0.05, "material": "m", "thickness_points": 5, **body}],
                      "material": {"m": {**J2, "return_mapping": method}}}, "test")
    model, lb = serial_block(scene)
    rng = np.random.default_rng(11)
    q1 = model.X0 + 0.002 * rng.standard_normal(model.ndofs)
    lb.commit(q1)                                   # a plastic committed state
    assert lb.section.committed[..., 3].max() > 0
    q = q1 + 0.001 * rng.standard_normal(model.ndofs)
    lb.resultants(q)
    plastic = (lb.section.trial[..., 3] > lb.section.committed[..., 3]).mean()
    assert 0.2 < plastic < 1.0                      # yielding and elastic points both present
    K = assembled_tangent(lb, q, model.ndofs)
    Kfd = central_difference_jacobian(lambda x: assembled_force(lb, x, model.ndofs), q, 1e-7)
    # consistent tangent: central differences agree to ~1e-8 relative (none of the 270
    # layer points sits within h of the yield surface in this state)
    assert np.abs(K - Kfd).max() < 1e-6 * np.abs(K).max()


TENSION = """
# uniaxial tension of a strip to 10x the yield strain; lateral contraction free
[[body]]
name = "s"
surface = "rectangle"
lengths = [2.0, 0.5]
divisions = [4, 2]
thickness = 0.1
material = "m"
thickness_points = 3

[material.m]
model = "j2"
E = 1.2e7
nu = 0.3
yield_stress = 2.4e4
hardening = 1.2e4

# an edge held at one x: r.x along the edge and hence its derivative along the edge, r_v.x
[[fix]]
at = ["s:u=0"]
coords = ["r.x", "r_v.x", "r.z", "r_u.z", "r_v.z"]

[[fix]]
at = ["s:u=1"]
coords = ["r_v.x"]

[[fix]]
at = ["s:node(0,0)"]
coords = ["r.y"]

[[prescribe]]
at = ["s:u=1"]
coords = ["r.x"]
value = 0.04

[analysis]
steps = 16
tolerance = 1e-10

[[probe]]
name = "F"
at = ["s:u=1"]
quantity = "reaction.x"

[[probe]]
name = "dx"
at = ["s:u=1"]
quantity = "u.x"
"""


def test_uniaxial_tension_reaction_is_analytic(tmp_path):
    scene = tmp_path / "tension.toml"
    scene.write_text(TENSION)
    run_cli(["run", scene, "--out", tmp_path / "o", "--quiet"])
    h = read_history(tmp_path / "o")
    E, sy, K, L, b, t = 1.2e7, 2.4e4, 1.2e4, 2.0, 0.5, 0.1
    stretch = h["dx"] / L                               # ε = Δ/L, F11 = 1 + ε
    Egl = stretch + 0.5 * stretch**2                    # Green-Lagrange E11
    # uniaxial plane stress in S(E): elastic S = E E11, after yield the 1-D tangent E K/(E + K)
    S = np.where(E * Egl <= sy, E * Egl, sy + E * K / (E + K) * (Egl - sy / E))
    F_exact = (1 + stretch) * S * b * t                 # nominal force: P = F S over the reference area
    assert stretch[-1] > 10 * sy / E
    assert np.all(np.abs(h["F"] - F_exact) <= 0.005 * F_exact)


def strip(tmp_path, points, divisions, ranks=1, extra=()):
    out = tmp_path / f"strip{points}_{divisions[0]}x{divisions[1]}_{ranks}"
    run_cli(["run", RUNS / "li2021_5_1_strip_plastic.toml", "--out", out, "--quiet",
             "--set", f"body.strip.thickness_points={points}",
             "--set", f"body.strip.divisions=[{divisions[0]},{divisions[1]}]", *extra], ranks=ranks)
    return read_history(out)


def test_li2021_5_1_strip_through_thickness_convergence_and_crosscheck(tmp_path):
    """§5.1 strip on a 60x2 mesh (both corners driven to w = 4 in 20 steps).

    7 vs 9 Gauss points agree within 1 % over the whole curve.  On the paper's 30x1 mesh
    they differ by 1.1 % at one step (w = 2.6), where the yield front crosses a layer of
    the root element; 60x2 spreads the plastic zone over more in-plane points (0.9 %).
    Cross-check (OpenSees, refs/plastic_cantilever_crosscheck.csv) within 3 % against
    its ShellNLDKGQ 7-layer and ASDShellQ4 21-layer curves: OpenSees integrates with
    equal layers by the midpoint rule, whose bending stiffness is short by 1/n² (2 %
    for 7 layers: its 7-layer ASDShellQ4 curve starts 2.6 % below ours and below
    beam theory), while Gauss points integrate the elastic part exactly; the rest is
    the other element (Reissner-Mindlin, corotational) and the anticlastic edges."""
    h7 = strip(tmp_path, 7, (60, 2))
    h9 = strip(tmp_path, 9, (60, 2))
    assert np.allclose(h7["wA"], np.arange(1, 21) * 0.2, rtol=1e-10)
    assert np.all(np.abs(h9["F"] / h7["F"] - 1) < 0.01)
    ref = reference_table("plastic_cantilever_crosscheck.csv")[1:]
    assert np.allclose(ref[:, 0], h7["wA"])
    for col in (3, 4):                                   # ASDShellQ4 21 layers, ShellNLDKGQ 7 layers
        assert np.all(np.abs(h7["F"] / ref[:, col] - 1) < 0.03), col
    assert h7["eps_p_max"][0] == 0 and h7["eps_p_max"][-1] > 0.01   # yields on the way


@pytest.mark.mpi
def test_plastic_strip_one_and_two_ranks_agree(tmp_path):
    extra = ("--set", "analysis.tolerance=1e-9")
    h1 = strip(tmp_path, 5, (30, 1), 1, extra)
    h2 = strip(tmp_path, 5, (30, 1), 2, extra)
    assert np.array_equal(h1["iterations"], h2["iterations"])
    for name in ("wA", "eps_p_max"):
        assert np.abs(h1[name] - h2[name]).max() <= 1e-10 * np.abs(h1[name]).max()
    # the reaction: a sum of cancelling element forces, see test_parallel.py
    assert np.abs(h1["F"] - h2["F"]).max() <= 1e-9 * np.abs(h1["F"]).max()


def test_newton_converges_quadratically_in_the_plastic_range(petsc_options):
    from ancf_petsc.assembly.assembler import Assembler
    from ancf_petsc.runner import prepare
    from ancf_petsc.solvers import options
    from ancf_petsc.solvers.static import run_static
    scene, model = prepare(RUNS / "li2021_5_1_strip_plastic.toml")
    opts = petsc_options
    # below the residual's round-off floor (~1e-8: the constraint rows' s·ulp(x), s ~ 4e6),
    # where PETSc's step test |δx| <= 1e-8 |x| on the fresh tangent ends each step: all the
    # iterations Newton can take, a few more than the scene's 1e-6 of the force increment
    opts.setValue("snes_rtol", "1e-10")
    scope = options.scene_options(scene, options.OptionsScope())    # (the fixture restores the database)
    asm = Assembler(model, PETSc.COMM_SELF)
    options.linear_solver_defaults(scope, asm.symmetric)
    histories = []
    run_static(scene["analysis"], asm, lambda rec: histories.append(
        (rec.step, asm.measures.max_plastic_strain({"strip"}), rec.solver.residual_history)), log=lambda *a: None)
    step, eps_p, r = histories[-1]                      # w = 4: deep in the plastic range
    assert eps_p > 0.01
    r = np.array(r)
    # the round-off floor of the residual is ~1e-11 r0 here (seen: 716 -> 1.1e-8)
    r = r[r > 1e-9 * r[0]]
    # quadratic: log(r_{k+1}/r_k) / log(r_k/r_{k-1}) -> 2; asserted > 1.7 on the last pair
    rates = np.log(r[2:] / r[1:-1]) / np.log(r[1:-1] / r[:-2])
    assert len(r) >= 4 and rates[-1] > 1.7, (r, rates)


def test_uniaxial_stretch_to_50_percent_follows_the_stated_law(tmp_path):
    """Large strain (issue 13 item 5d): a flat J2 strip stretched uniaxially to 50 %
    (tests/data/scenes/uniaxial_strip.toml; both ends kept straight, the edges free to
    contract).  The model's law is stated in Green-Lagrange strain E and second
    Piola-Kirchhoff stress S with an additive plastic strain, so in uniaxial plane stress
    S = E·E_xx up to σ_y, then S = σ_y + E K/(E + K) (E_xx - σ_y/E); the end force is
    F = λ S b h (first Piola-Kirchhoff, λ the stretch).  The strain is uniform, so the
    element reproduces it to the Newton tolerance (1e-10; seen 2e-11) at every step up
    to E_xx = 0.625, far past yield (ε_p 0.62)."""
    from conftest import ROOT
    run_cli(["run", ROOT / "tests" / "data" / "scenes" / "uniaxial_strip.toml", "--out", tmp_path, "--quiet"])
    h = read_history(tmp_path)
    E, sy, K, b, t, L = 1.2e7, 2.4e4, 1.2e5, 1.0, 0.1, 10.0
    lam = 1 + h["stretch"] / L
    Exx = 0.5 * (lam ** 2 - 1)
    S = np.where(E * Exx <= sy, E * Exx, sy + E * K / (E + K) * (Exx - sy / E))
    assert lam[-1] == pytest.approx(1.5) and h["eps_p_max"][-1] > 0.6
    assert np.abs(h["F"] / (lam * S * b * t) - 1).max() < 1e-8
