"""Published elastic shell benchmarks (Sze, Liu, Lo 2004) through the command line."""
import numpy as np

from conftest import RUNS, read_history, reference_table, run_cli


def within_table(ours, table, rel=0.01, abs_small=0.005, small=0.5):
    """1 % of the tabulated value; 0.005 absolute below 0.5 (the table has three decimals)."""
    tol = np.where(np.abs(table) < small, abs_small, rel * np.abs(table))
    return np.abs(ours - table) <= tol


def test_sze_3_1_end_shear_all_load_levels(tmp_path):
    run_cli(["run", RUNS / "sze_3_1_end_shear.toml", "--out", tmp_path, "--quiet"])
    h = read_history(tmp_path)
    ref = reference_table("sze2004_3_1_cantilever_end_shear.csv")[1:]      # 20 levels 0.05 .. 1.00
    assert np.allclose(h["load_factor"], ref[:, 0], atol=1e-12)
    # ABAQUS S4R (Sze's table, three decimals): within 0.3 % of the value, or 0.001 (twice the
    # table's rounding) where the value is below 1/3; measured: at most 0.24 % of -u above 0.5
    # and 0.10 % of w at any level (docs/validation.md states these)
    ok_u = within_table(-h["u_tip"], ref[:, 1], rel=0.003, abs_small=0.001, small=1 / 3)
    ok_w = within_table(h["w_tip"], ref[:, 2], rel=0.003, abs_small=0.001, small=1 / 3)
    assert ok_u.all(), np.c_[ref[:, 1], -h["u_tip"]][~ok_u]
    assert ok_w.all(), np.c_[ref[:, 2], h["w_tip"]][~ok_w]
    # equilibrium: the support carries the whole end shear Pmax * λ = 4 λ
    assert np.allclose(h["support_z"], -4.0 * h["load_factor"], rtol=1e-8)


def test_sze_3_2_roll_up_against_analytic(tmp_path):
    """16x1 mesh, 20 equal moment steps to M = 2π EI/L (a full circle).

    Analytic inextensible Euler-Bernoulli roll-up: -u = L - (L/θ) sin θ, w = (L/θ)(1 - cos θ),
    θ = M L/EI. Tolerance 0.4 % of L at every level (measured 0.13 %): the Kirchhoff-Love strip is not the
    inextensible beam; at full roll-up it curls across its width (χ22 ≈ 0.008 with
    ν = 0, a geometrically nonlinear shell effect) and its edge fibres shorten by
    ~4e-4, which moves the tip by up to 0.14 % of L whatever the mesh (checked with
    16, 24, 32 and 64 elements).  ABAQUS S4R deviates the same way (0.407 vs 0.405 at 0.9)."""
    run_cli(["run", RUNS / "sze_3_2_end_moment.toml", "--out", tmp_path, "--quiet"])
    h = read_history(tmp_path)
    L = 12.0                       # EI = 100, so θ = M L/EI = 2π λ
    theta = h["load_factor"] * 2 * np.pi
    u_exact = L - L / theta * np.sin(theta)
    w_exact = L / theta * (1 - np.cos(theta))
    assert len(theta) == 20
    assert np.abs(-h["u_tip"] - u_exact).max() <= 0.004 * L, np.abs(-h["u_tip"] - u_exact).max() / L
    assert np.abs(h["w_tip"] - w_exact).max() <= 0.004 * L, np.abs(h["w_tip"] - w_exact).max() / L
    # the circle closes: the tip returns to the clamp (x = 0) within 1 % of L
    assert abs(L + h["u_tip"][-1]) < 0.01 * L


def test_macneal_harder_pinched_hemisphere(tmp_path):
    """The pinched hemisphere with an 18° hole (MacNeal & Harder 1985; Sze §3.4's setup) in
    its linear range: radial displacement under the loads per unit load against 0.094.  The
    reference has two digits (±0.5 %); the 16x16 quarter gives 0.09337 and its mesh
    converges to 0.09352 (64x64, bench/stability.md), so 1 % bounds the reference's rounding
    plus this mesh's 0.15 %.  The inward load's displacement mirrors the outward one's to
    second order in the load (the loads are 1e-3 of the reference's: measured 1.1e-5, 1e-4
    allowed)."""
    run_cli(["run", RUNS / "macneal_harder_hemisphere.toml", "--out", tmp_path, "--quiet"])
    h = read_history(tmp_path)
    u_a, u_b = h["u_A"][-1] / 1e-3, h["u_B"][-1] / 1e-3
    assert abs(u_a / 0.094 - 1) < 0.01, u_a
    assert abs(-u_b / u_a - 1) < 1e-4, (u_a, u_b)
