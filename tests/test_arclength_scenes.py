"""Arc length on shells: Sze et al. §3.8 roof, agreement with Newton, the §5.2 pinched cylinder."""
import json
import re

import numpy as np
import pytest

from conftest import REFS, RUNS, read_history, reference_table, run_cli


def first_crossing(x, y, target):
    """y where x first reaches target (linear between the two increments around it)."""
    k = int(np.argmax(x >= target))
    assert x[k] >= target
    return y[k - 1] + (y[k] - y[k - 1]) * (target - x[k - 1]) / (x[k] - x[k - 1])


def test_hinged_roof_follows_sze_through_both_limit_points(tmp_path):
    run_cli(["run", RUNS / "sze_3_8_hinged_roof.toml", "--out", tmp_path, "--quiet"])
    h = read_history(tmp_path)
    w, P = -h["W_C"], h["load_factor"]                     # P / Pmax, Pmax = 3000
    ref = reference_table("sze2004_3_8_hinged_roof_h12p7_isotropic.csv")
    Pr, wr = ref[:, 0], ref[:, 1]
    assert w[-1] >= 30.0                                    # through the whole tabulated path
    # limit loads: the maximum before the snap and the minimum after it (measured 0.20 % and
    # 0.85 % below S4R's; asserted at 3x: 0.6 % and 2.5 %)
    assert abs(P[w < 15].max() / Pr[wr < 15].max() - 1) < 0.006
    assert abs(P[(w > 15) & (w < 25)].min() / Pr[(wr > 15) & (wr < 25)].min() - 1) < 0.025
    # the descending branch is traced: the load falls between the two limit points
    k_max, k_min = np.argmax(np.where(w < 15, P, -1)), np.argmin(np.where((w > 15) & (w < 25), P, 9))
    assert k_max < k_min and np.all(np.diff(P[k_max:k_min + 1]) < 0)
    # an elastic scene takes neither default accuracy bound (they exist for J2 paths only)
    path = json.loads((tmp_path / "run.json").read_text())["path"]
    assert path["plastic_increment_bound"] is None and path["dissipation_share_bound"] is None
    assert path["refined_increments"] == 0
    # rising branches: displacement at matched load (8x8 mesh; S4R table): measured 1.1 % on
    # the first, 0.49 % on the second; asserted 3 % and 1.5 %
    rising1 = (wr > 0) & (wr < 10.0)
    ours1 = np.interp(Pr[rising1], P[:k_max + 1], w[:k_max + 1])
    assert np.all(np.abs(ours1 / wr[rising1] - 1) < 0.03)
    rising2 = wr > 21.0
    ours2 = np.interp(Pr[rising2], P[k_min:], w[k_min:])
    assert np.all(np.abs(ours2 / wr[rising2] - 1) < 0.015)


ARCLENGTH = """
[analysis]
type = "arclength"
initial_load_factor = 0.05
max_arc_length = {dl}
tolerance = 1e-8
stop = {{ probe = "load_factor", above = 1.0 }}
"""


@pytest.mark.parametrize("scene,column,dl", [("sze_3_1_end_shear.toml", "w_tip", 0.5),
                                            ("li2021_5_1_strip_elastic.toml", "F", 0.3)],
                         ids=["force", "prescribed-displacement"])
def test_bordered_solve_reproduces_newton(tmp_path, scene, column, dl):
    text = (RUNS / scene).read_text()
    text = re.sub(r"\[analysis\][^\[]*", ARCLENGTH.format(dl=dl), text, count=1)
    (tmp_path / "al.toml").write_text(text)
    run_cli(["run", RUNS / scene, "--out", tmp_path / "newton", "--quiet", "--set", "analysis.steps=40",
             "--set", "analysis.tolerance=1e-10"])
    run_cli(["run", tmp_path / "al.toml", "--out", tmp_path / "al", "--quiet"])
    hn, ha = read_history(tmp_path / "newton"), read_history(tmp_path / "al")
    assert len(ha["step"]) >= 5 and ha["load_factor"][-1] >= 1.0
    inside = ha["load_factor"] <= 1.0
    # Newton's path at 40 equal steps, interpolated (cubic) at the arc-length load
    # factors: interpolation error of these smooth curves is below 1e-4 relative
    from numpy.polynomial import polynomial as npp
    lam_n = np.r_[0.0, hn["load_factor"]]
    y_n = np.r_[0.0, hn[column]]
    for lam, y in zip(ha["load_factor"][inside], ha[column][inside]):
        k = np.clip(np.searchsorted(lam_n, lam) - 2, 0, len(lam_n) - 4)
        c = npp.polyfit(lam_n[k:k + 4], y_n[k:k + 4], 3)
        assert abs(npp.polyval(lam, c) - y) <= 1e-4 * np.abs(y_n).max()


@pytest.mark.mpi
def test_roof_one_and_two_ranks_agree(tmp_path):
    args = ["--quiet", "--set", "analysis.max_steps=30"]
    run_cli(["run", RUNS / "sze_3_8_hinged_roof.toml", "--out", tmp_path / "n1", *args], check=False)
    run_cli(["run", RUNS / "sze_3_8_hinged_roof.toml", "--out", tmp_path / "n2", *args], ranks=2, check=False)
    h1, h2 = read_history(tmp_path / "n1"), read_history(tmp_path / "n2")
    assert len(h1["step"]) == len(h2["step"]) == 30
    assert np.array_equal(h1["iterations"], h2["iterations"])
    for name in ("load_factor", "W_C", "time"):
        assert np.abs(h1[name] - h2[name]).max() <= 1e-10 * np.abs(h1[name]).max(), name


def test_pinched_cylinder_16x16_unattended_follows_the_fine_path_to_w_150(tmp_path):
    """The paper's §5.2 scene as it is (16x16, the default accuracy bounds) on one rank (the
    paper's two ranks take the same 461 increments to the same P at every station here, to the
    printed digits; the rank agreement of arc length is test_roof_one_and_two_ranks_agree's;
    one rank costs 24 core-seconds against two ranks' 40), stopped
    at w = 150 (half of the path: the whole path to w = 299 is a 53 s run here, 108 s beside the
    suite's other worker, and it is the bench's: bench/paths.md runs it to 299 under every
    first increment and cap, bench/path_accuracy.md against one finer reference), follows the
    fine-stepped path of the same mesh unattended: the reference table
    tests/data/refs/li2021_5_2_16x16_fine_path.csv, made by scripts/ref_li2021_5_2_fine_path.py
    (every increment Δl <= 1 and both bounds off, so it does not depend on them).  P / P_ref - 1
    at w = 50, 100, 150 (measured at a736ad6, the dissipation share 5e-3; `--check` of that
    script gives the whole path: further -0.46, -0.14, -0.15 % at w = 200, 250, 299):

        -0.09 -0.19 -0.65 %   mean |.| 0.31 %

    Asserted: every station within 1 % (the worst measured, w = 150, at 1.5x) and the mean
    below 0.45 % (1.5x); the bounds' own effect is tested alone on 8x8 below."""
    run_cli(["run", RUNS / "li2021_5_2_pinched_cylinder.toml", "--out", tmp_path, "--quiet",
             "--set", 'analysis.stop={probe = "wA", below = -150.0}'])
    h = read_history(tmp_path)
    w, P = -h["wA"], h["load_factor"]
    assert w[-1] >= 150.0 and h["eps_p_max"][-1] > 0.01
    # initial slope against the linear elastic solution (refs: w/P = 1.82488e-2 mm/N for
    # this geometry, full load): 16x16 is within 5 % of it in the first increment
    assert abs(w[0] / P[0] / 1.82488e-2 - 1) < 0.05
    ref = np.loadtxt(REFS / "li2021_5_2_16x16_fine_path.csv", delimiter=",", skiprows=2)
    stations = (50.0, 100.0, 150.0)
    err = np.array([first_crossing(w, P, t) / first_crossing(ref[:, 0], ref[:, 1], t) - 1 for t in stations])
    assert np.abs(err).mean() < 0.0045 and np.abs(err).max() < 0.01, err


def test_pinched_cylinder_8x8_by_displacement_control(tmp_path):
    """On 8x8 the cylindrical constraint turns back at a local buckle (w = 124, P = 2600)
    onto the elastic unloading branch that plasticity opens and never reaches 299 (see
    bench/arclength.md); controlling the load point's displacement (analysis.control =
    "wA") gets through every load drop to 299 unattended, w growing at every increment.
    The increments land exactly on the paper's Fig. 7 stages (output.stages), and
    fields.h5 holds the shape at each.  Regression values (this code, 8x8, 1 rank; the
    mesh is too coarse to be accurate: the 16x16 values are 2080, 5246, 28205; the landing
    steps alone move them by 2 %: the path is sensitive to increments, bench/arclength.md)."""
    import h5py
    run_cli(["run", RUNS / "li2021_5_2_pinched_cylinder.toml", "--out", tmp_path, "--quiet",
             "--set", "body.cyl.divisions=[8,8]", "--set", 'analysis.control="wA"'])
    h = read_history(tmp_path)
    w, P = -h["wA"], h["load_factor"]
    assert w[-1] >= 299.0 and np.all(np.diff(w) > 0) and np.diff(w).max() <= 8.0 + 1e-9
    assert (np.diff(P) < 0).any()                      # load drops passed (local buckles)
    values = [first_crossing(w, P, t) for t in (100.0, 200.0, 299.0)]
    assert np.allclose(values, [1825.0, 6507.2, 33287.7], rtol=0.01), values
    stages = [52.2, 100.5, 152.8, 180.4, 210.4, 234.7, 265.1, 299.0]
    for st in stages:
        assert np.abs(w - st).min() < 1e-9 * st, st
    with h5py.File(tmp_path / "fields.h5") as f:
        wf = -f["displacement"][:, -1, 2]                  # the loaded node is the last one
    for st in stages:
        assert np.abs(wf - st).min() < 1e-9 * st, st


def _loads(h, stations=(50.0, 100.0, 150.0, 200.0, 250.0, 299.0)):
    return np.array([first_crossing(-h["wA"], h["load_factor"], t) for t in stations])


# the safeguards of plastic paths, each shown alone: the increments as given (no turn control)
AS_GIVEN = ["--set", 'analysis.step_control="plain"']
PLAIN = [*AS_GIVEN, "--set", "analysis.max_plastic_increment=0",       # the paper's increments: no accuracy bound
         "--set", "analysis.max_dissipation_share=0"]
STRAIN_BOUND_ONLY = [*AS_GIVEN, "--set", "analysis.max_dissipation_share=0"]


# the tests that read it run in one pytest worker (scripts/test: --dist loadgroup), which makes it once
FINE_REFERENCE_GROUP = pytest.mark.xdist_group("li2021_5_2_8x8_fine_reference")


@pytest.fixture(scope="module")
def fine_reference(tmp_path_factory):
    """A fine displacement-controlled run of the 8x8 cylinder (Δw <= 1 mm), once for the
    tests that compare against it."""
    fine = tmp_path_factory.mktemp("fine")
    run_cli(["run", RUNS / "li2021_5_2_pinched_cylinder.toml", "--out", fine, "--quiet",
             "--set", "body.cyl.divisions=[8,8]", "--set", 'analysis.control="wA"',
             "--set", "analysis.max_arc_length=1.0", "--set", "analysis.initial_load_factor=2.0"])
    return read_history(fine)


@FINE_REFERENCE_GROUP
def test_pinched_cylinder_8x8_retrace_watch_keeps_the_loading_path(tmp_path, fine_reference):
    """8x8 with the scene's cylindrical constraint and plain increments (no plastic bound):
    at increment 82 (w = 136) the constraint takes the elastic unloading branch (w back, P
    down, no plastic work); analysis.retrace = "switch" (the default) rejects that increment
    and goes on by displacement control of wA, and 2 % past that turn (SWITCH_BACK_PAST,
    increment 86) by the cylindrical constraint again, to 299 without another retrace, P > 0
    throughout.  Against a fine displacement-controlled reference of the same mesh (Δw <= 1
    mm): within 3 % at the six stations (the issue's goal; seen 0.81 %, 1.2 % when
    displacement control finished the run)."""
    default = tmp_path / "default"
    run_cli(["run", RUNS / "li2021_5_2_pinched_cylinder.toml", "--out", default, "--quiet",
             "--set", "body.cyl.divisions=[8,8]", *PLAIN])
    h, ref = read_history(default), fine_reference
    w, P = -h["wA"], h["load_factor"]
    assert w[-1] >= 299.0 and P.min() > 0
    path = json.loads((default / "run.json").read_text())["path"]
    assert path["rejected_increments"] == 1
    to, at = [sw["to"] for sw in path["switches"]], [sw["increment"] for sw in path["switches"]]
    assert to == ["displacement control", "cylindrical"] and at[0] < at[1], path["switches"]
    i_turn, i_back = at[0] - 2, at[1] - 2         # rows of the last accepted increments before each switch
    assert w[i_back] > 1.02 * w[:i_turn + 1].max() - 1e-9   # the return waited until past the turn
    assert path["min_load_factor"] > 0 and path["largest_retrace"] < 0.01 * 299   # a dissipating snap-back only
    err = np.abs(_loads(h) / _loads(ref) - 1).max()
    assert err < 0.03, err


@FINE_REFERENCE_GROUP
def test_plastic_increment_bound_makes_the_path_independent_of_the_arc_length(tmp_path, fine_reference):
    """Without a max_arc_length (one long increment after another), plain increments
    return whole local buckles in one step and are 10 % off the fine path at w = 100
    (measured 10.5 %); the default bound on the plastic strain increment (0.3 of the yield
    strain) alone (the dissipation-share bound off) keeps the same run within 3 % of it at
    every station (measured 1.4 %, as with max_arc_length = 8: 1.35 %), retrying the
    increments that overshoot."""
    ref = fine_reference
    errs = {}
    for label, extra in (("bounded", STRAIN_BOUND_ONLY), ("plain", PLAIN)):
        out = tmp_path / label
        run_cli(["run", RUNS / "li2021_5_2_pinched_cylinder.toml", "--out", out, "--quiet",
                 "--set", "body.cyl.divisions=[8,8]", "--set", "analysis.max_arc_length=1e9", *extra])
        h = read_history(out)
        assert -h["wA"][-1] >= 299.0 and h["load_factor"].min() > 0
        errs[label] = np.abs(_loads(h) / _loads(ref) - 1).max()
        path = json.loads((out / "run.json").read_text())["path"]
        if label == "bounded":
            assert path["plastic_increment_bound"] == pytest.approx(0.3 * 24.3 / 3000.0)
            assert path["refined_increments"] >= 1
            assert path["largest_plastic_increment"] <= 1.5 * path["plastic_increment_bound"]
        else:
            assert path["plastic_increment_bound"] is None and path["refined_increments"] == 0
        assert path["dissipation_share_bound"] is None          # 0 turns the share bound off
    assert errs["bounded"] < 0.03 and errs["plain"] > 0.05, errs


@FINE_REFERENCE_GROUP
def test_turn_control_alone_keeps_an_uncapped_plastic_path_near_the_fine_path(tmp_path, fine_reference):
    """The default step control with no cap on the arc length and both plastic bounds off: the
    increments the paper's plain method takes here are 10 % off the fine path (the test above);
    shortened wherever the path turns more than max_turn (and kept at its corners, where
    plastic flow sets in or stops), the run stays within 2.5 % of the fine reference at the six
    stations (seen 0.82 %; asserted at 3x)."""
    out = tmp_path / "turn"
    run_cli(["run", RUNS / "li2021_5_2_pinched_cylinder.toml", "--out", out, "--quiet",
             "--set", "body.cyl.divisions=[8,8]", "--set", "analysis.max_arc_length=1e9",
             "--set", "analysis.max_plastic_increment=0", "--set", "analysis.max_dissipation_share=0"])
    h = read_history(out)
    path = json.loads((out / "run.json").read_text())["path"]
    assert path["step_control"] == "auto" and path["turn_refinements"] >= 1 and path["coarse_increments"] == 0
    assert path["plastic_increment_bound"] is None and path["refined_increments"] == 0
    err = np.abs(_loads(h) / _loads(fine_reference) - 1).max()
    assert err < 0.025, err


@FINE_REFERENCE_GROUP
def test_dissipation_share_bound_refines_the_early_plastic_range(tmp_path, fine_reference):
    """The default analysis.max_dissipation_share = 5e-3 (no increment dissipates more than
    0.5 % of the work done up to its end): every accepted increment within 1.5x the bound (the
    retry threshold, as for the strain bound), some increments retried, more increments than
    the strain bound alone, and P at the six stations within the issue's 3 % of the fine
    displacement-controlled reference (measured 1.28 %, 731 increments; 1.19 % with the
    former default 6e-3; the strain bound alone 1.4 %, test above).
    That reference is itself 1.4 % off the Δl <= 1 arc-length path on this mesh
    (bench/paths.md), so the accuracy gained is the bench's to show: against one finer
    arc-length reference 0.34 % here with 5e-3, 0.40 % with the step control before "auto"
    (bench/path_accuracy.md)."""
    ref = fine_reference
    out = tmp_path / "share"
    run_cli(["run", RUNS / "li2021_5_2_pinched_cylinder.toml", "--out", out, "--quiet",
             "--set", "body.cyl.divisions=[8,8]", "--set", "analysis.max_arc_length=1e9", *AS_GIVEN])
    h = read_history(out)
    assert -h["wA"][-1] >= 299.0 and h["load_factor"].min() > 0
    info = json.loads((out / "run.json").read_text())
    path = info["path"]
    assert path["dissipation_share_bound"] == 5e-3 and path["refined_increments"] >= 1
    assert 0.5 * 5e-3 < path["largest_dissipation_share"] <= 1.5 * 5e-3
    assert info["steps"] > 392      # the strain bound alone on this mesh (bench/paths.md at 037bba1: 392)
    err = np.abs(_loads(h) / _loads(ref) - 1).max()
    assert err < 0.03, err


def test_retrace_stop_names_the_increment(tmp_path):
    """analysis.retrace = "stop": the same 8x8 run (plain increments) ends with exit 3 at the increment that
    turned back, every accepted increment kept (all on the loading path)."""
    proc = run_cli(["run", RUNS / "li2021_5_2_pinched_cylinder.toml", "--out", tmp_path, "--quiet",
                    "--set", "body.cyl.divisions=[8,8]", "--set", 'analysis.retrace="stop"', *PLAIN], check=False)
    assert proc.returncode == 3
    assert re.search(r"increment 82 \(load factor [0-9.]+ -> [0-9.]+\): the path turns back: the stop probe went "
                     r"back .* elastic unloading; nothing of it was kept", proc.stderr), proc.stderr
    h = read_history(tmp_path)
    assert len(h["step"]) == 81 and h["load_factor"].min() > 0
    info = json.loads((tmp_path / "run.json").read_text())
    assert info["converged"] is False and info["path"]["rejected_increments"] == 1


def test_retrace_allow_keeps_the_plain_path_but_records_it(tmp_path):
    """analysis.retrace = "allow" (the paper's plain method) on 8x8 without an arc-length cap:
    the cylindrical constraint takes the elastic unloading branch and reaches w = 299 through
    negative loads (bench/strategies.md: P down to -2900); the run keeps that path, as asked,
    but run.json counts the flagged increments and names the first (the same increment 47 that
    "stop" ends at, the table's)."""
    run_cli(["run", RUNS / "li2021_5_2_pinched_cylinder.toml", "--out", tmp_path, "--quiet",
             "--set", "body.cyl.divisions=[8,8]", "--set", 'analysis.retrace="allow"',
             "--set", "analysis.max_arc_length=1e9", *PLAIN])
    path = json.loads((tmp_path / "run.json").read_text())["path"]
    assert path["min_load_factor"] < 0 and path["rejected_increments"] == 0 and not path["switches"]
    assert path["allowed_retraces"] >= 1
    assert path["first_allowed_retrace"].startswith("increment 47: the stop probe went back"), path


def test_predictor_tangent_last_saves_a_factorisation_per_increment_on_the_same_path(tmp_path):
    """analysis.predictor_tangent = "last" (default) solves the predictor with the tangent
    factored at the last iterate of the increment just converged instead of a new one at
    the converged state ("converged", the paper's).  On the 8x8 cylinder to w = 60 (plastic from
    increment 6, two refined increments): the same increments and Newton iterations, one factorisation
    less per increment after the first (a refined or rejected increment rebuilds), and the
    path the same to the tolerance: both runs converge every increment to a residual of 1e-6
    of the forces in equilibrium, from predictors that differ by one quadratic correction's
    change of the tangent, so 1e-6 of the path's range bounds the difference (seen 7e-8)."""
    runs = {}
    for kind in ("last", "converged"):
        out = tmp_path / kind
        run_cli(["run", RUNS / "li2021_5_2_pinched_cylinder.toml", "--out", out, "--quiet",
                 "--set", "body.cyl.divisions=[8,8]", "--set", f'analysis.predictor_tangent="{kind}"',
                 "--set", 'analysis.stop={probe = "wA", below = -60.0}', *AS_GIVEN])
        runs[kind] = read_history(out), json.loads((out / "run.json").read_text())
    (h_last, i_last), (h_conv, i_conv) = runs["last"], runs["converged"]
    assert i_last["steps"] == i_conv["steps"] and np.array_equal(h_last["iterations"], h_conv["iterations"])
    for name in ("load_factor", "wA"):
        assert np.abs(h_last[name] - h_conv[name]).max() <= 1e-6 * np.abs(h_conv[name]).max(), name
    saved = i_conv["work"]["factorizations"] - i_last["work"]["factorizations"]
    path = i_last["path"]
    assert i_conv["steps"] - 1 - path["refined_increments"] - path["rejected_increments"] <= saved <= i_conv["steps"]
    assert i_last["work"]["newton_iterations"] == i_conv["work"]["newton_iterations"]


def test_predictor_tangent_is_validated(tmp_path):
    proc = run_cli(["run", RUNS / "li2021_5_2_pinched_cylinder.toml", "--out", tmp_path, "--quiet",
                    "--set", 'analysis.predictor_tangent="fresh"'], check=False)
    assert proc.returncode == 2 and "analysis.predictor_tangent" in proc.stderr, proc.stderr
