"""Analyses in sequence ([[analysis]] tables, io/sequence.py, sequence_runner.py): each
from the state the one before left, loads kept at the value they reached; against closed
forms (the pre-stressed beam, a plate's buckling under a transverse tension), against the
same loads in one analysis, and on 1 and 2 ranks."""
import csv
import json
import math
import tomllib

import numpy as np
import pytest
import tomli_w

from conftest import RUNS, read_history, run_cli
from helpers import rectangle_toml

STRIP = RUNS / "strip_pretension_modes.toml"
EI, RHO_A, L = 2.1e11 * 0.05 * 0.01 ** 3 / 12, 7800.0 * 0.05 * 0.01, 1.0


def omegas(folder):
    with open(folder / "modes.csv") as f:
        return np.array([float(r["omega"]) for r in csv.DictReader(f)])


def prestressed_beam(T, count=3):
    """ω_n = (nπ/L)² √(EI/ρA) √(1 + T L²/(n²π² EI)), pinned ends (Blevins, Table 8-10)."""
    n = np.arange(1, count + 1)
    return (n * math.pi / L) ** 2 * math.sqrt(EI / RHO_A) * np.sqrt(1 + T * L ** 2 / (n ** 2 * math.pi ** 2 * EI))


def test_pretension_then_modes_match_the_prestressed_beam(tmp_path):
    """A static pretension T = π²EI/L², then the modes about the stretched state: the first
    three within 1e-3 of the pre-stressed beam (measured 3e-5 / 4e-5 / 1.6e-4: the 48
    elements' mesh error, and the stretch T/EA = 8e-5 the formula leaves out), and their
    ratios to the unstressed modes of the same mesh within 2e-4 of √(1 + T L²/(n²π²EI))
    (the mesh error cancels).  The sequence's folder: one subfolder per analysis, run.json
    listing both outcomes."""
    out = tmp_path / "o"
    run_cli(["run", STRIP, "--out", out, "--quiet"])
    T = 172718.0 * 0.05
    w = omegas(out / "modes")
    assert np.all(np.abs(w - prestressed_beam(T)) < 1e-3 * prestressed_beam(T)), (w, prestressed_beam(T))
    run = json.loads((out / "run.json").read_text())
    assert run["exit_status"] == 0 and run["finished"] and [a["name"] for a in run["sequence"]] == ["pretension",
                                                                                                  "modes"]
    assert all(a["exit_status"] == 0 for a in run["sequence"])
    # the unstressed strip: the modal analysis alone (its load does not enter)
    raw = tomllib.loads(STRIP.read_text())
    raw["analysis"] = {"type": "modal", "modes": 3}
    for ld in raw["load"]:
        ld.pop("analysis")
    alone = tmp_path / "alone.toml"
    alone.write_text(tomli_w.dumps(raw))
    run_cli(["run", alone, "--out", tmp_path / "a", "--quiet"])
    ratio = w / omegas(tmp_path / "a")
    n = np.arange(1, 4)
    expected = np.sqrt(1 + T * L ** 2 / (n ** 2 * math.pi ** 2 * EI))
    assert np.all(np.abs(ratio - expected) < 2e-4 * expected), (ratio, expected)


def _strip_two_loads(tmp_path, sequence):
    """A cantilever strip (ν = 0: the clamp holds no Poisson contraction; the clamp holds the
    root's slope r_u in direction, not in length: r_u.x held would hold the stretch there and
    stiffen the first element, 1.6 % on the tip's stretch) with an axial pull and a tip shear: in two static analyses (the
    pull first, kept while the shear is added) or in one."""
    text = ('title = "two loads"\n' + rectangle_toml("strip", [1.0, 0.1], [8, 1], 0.01, 2.1e11, 0.0)
            + '\n[[fix]]\nat = ["strip:u=0"]\ncoords = ["r", "r_v", "r_u.y", "r_u.z"]\n'
            + '\n[[load]]\ntype = "line_force"\nat = ["strip:u=1"]\nvalue = [2.0e6, 0.0, 0.0]\n'
            + ('analysis = "pull"\n' if sequence else "")
            + '\n[[load]]\ntype = "line_force"\nat = ["strip:u=1"]\nvalue = [0.0, 0.0, 200.0]\n'
            + ('analysis = "shear"\n' if sequence else "")
            + '\n[[probe]]\nname = "w"\nat = ["strip:u=1"]\nquantity = "u.z"\n'
            + '\n[[probe]]\nname = "u"\nat = ["strip:u=1"]\nquantity = "u.x"\n')
    if sequence:
        text += ('\n[[analysis]]\nname = "pull"\ntype = "static"\nsteps = 2\ntolerance = 1e-10\n'
                 '\n[[analysis]]\nname = "shear"\ntype = "static"\nsteps = 4\ntolerance = 1e-10\n')
    else:
        text += '\n[analysis]\ntype = "static"\nsteps = 4\ntolerance = 1e-10\n'
    scene = tmp_path / ("sequence.toml" if sequence else "together.toml")
    scene.write_text(text)
    return scene


def test_a_pull_then_a_shear_ends_where_both_together_end(tmp_path):
    """Elastic, so the end state does not depend on the path: the second analysis starts
    where the pull left the strip (its first row: the pull's end), keeps the pull and adds
    the shear, and ends where one analysis of both loads ends (1e-7 of the tip's motion,
    both converged to 1e-10); the pull's own end against P L / (E A) within 2e-3 (measured
    1.4e-3 below: the nominal load on the Green strain, 1.5 ε)."""
    run_cli(["run", _strip_two_loads(tmp_path, True), "--out", tmp_path / "s", "--quiet"])
    run_cli(["run", _strip_two_loads(tmp_path, False), "--out", tmp_path / "t", "--quiet"])
    pull, shear = read_history(tmp_path / "s" / "pull"), read_history(tmp_path / "s" / "shear")
    both = read_history(tmp_path / "t")
    stretch = 2.0e6 * 0.1 * 1.0 / (2.1e11 * 0.1 * 0.01)
    assert abs(pull["u"][-1] - stretch) < 2e-3 * stretch
    assert abs(shear["u"][0] - pull["u"][-1]) < 0.3 * stretch      # (its first step: a quarter of the shear)
    for name in ("w", "u"):
        assert abs(shear[name][-1] - both[name][-1]) < 1e-7 * abs(both["w"][-1]), name


def _plate_buckling(tmp_path, tension):
    """The square plate of runs/plate_buckling_uniaxial.toml, first pulled across (a line
    force T along y on the edge y = b, the edge y = 0 held along y), then its buckling under
    the compression along x."""
    raw = tomllib.loads((RUNS / "plate_buckling_uniaxial.toml").read_text())
    raw["fix"][3] = {"at": ["plate:v=0"], "coords": ["r.y"]}
    raw["load"][0]["analysis"] = "buckle"
    raw["load"].append({"type": "line_force", "at": ["plate:v=1"], "value": [0.0, tension, 0.0],
                        "analysis": "pull"})
    raw["analysis"] = [{"name": "pull", "type": "static", "steps": 1, "tolerance": 1e-10},
                       {"name": "buckle", "type": "buckling", "modes": 1}]
    scene = tmp_path / "pulled_plate.toml"
    scene.write_text(tomli_w.dumps(raw))
    return scene


def test_a_transverse_tension_raises_the_buckling_load_by_itself(tmp_path):
    """D ∇⁴w + N_x w_xx - T w_yy = 0 on the simply supported square: the (1, 1) mode buckles
    at N_x = 4π²D/a² + T (Timoshenko & Gere §9.2 with N_y = -T).  A static pull T = 2e5 N/m
    across, then the buckling analysis of the compression: the load factor rises by T/N = 2
    (the pattern's N = 1e5 N/m) within 1 % of that rise (measured 1.9946: 0.27 %, the mesh's
    error on T w_yy; the stretch's own change of D, 1e-4, left out) and the whole within 1.2 %
    of the closed form on 16 x 16 (measured 0.46 % below; the mesh's error, tests/test_buckling.py)."""
    T, N = 2.0e5, 1.0e5
    run_cli(["run", _plate_buckling(tmp_path, T), "--out", tmp_path / "p", "--quiet"])
    run_cli(["run", RUNS / "plate_buckling_uniaxial.toml", "--out", tmp_path / "b", "--quiet",
             "--set", "analysis.modes=1"])

    def first(folder):
        with open(folder / "buckling.csv") as f:
            return float(next(csv.DictReader(f))["load_factor"])
    pulled, plain = first(tmp_path / "p" / "buckle"), first(tmp_path / "b")
    assert abs((pulled - plain) - T / N) < 1e-2 * T / N, (pulled, plain)
    D = 2.1e11 * 0.01 ** 3 / (12 * (1 - 0.3 ** 2))
    exact = (4 * math.pi ** 2 * D + T) / N
    assert abs(pulled - exact) < 1.2e-2 * exact, (pulled, exact)


def test_each_analysis_takes_the_options_of_its_prefix(tmp_path):
    """-modes_eps_type lapack reaches the analysis named modes as -eps_type lapack (its
    run.json says so), not the pretension before it; the frequencies those of the default
    solver (the pre-stressed beam's to 1e-3, as above)."""
    run_cli(["run", STRIP, "--out", tmp_path / "l", "--quiet", "-modes_eps_type", "lapack"])
    modal = json.loads((tmp_path / "l" / "modes" / "run.json").read_text())
    assert modal["modal"]["solver"].startswith("lapack"), modal["modal"]["solver"]
    static = json.loads((tmp_path / "l" / "pretension" / "run.json").read_text())
    assert "eps_type" not in static["options"]
    expected = prestressed_beam(172718.0 * 0.05)
    assert np.all(np.abs(omegas(tmp_path / "l" / "modes") - expected) < 1e-3 * expected)


def test_a_bad_analysis_of_a_sequence_is_refused_before_any_runs(tmp_path):
    """The second analysis' bad key, a load naming no analysis, a buckling analysis without a
    load pattern of its own: exit 2 naming the key, nothing written."""
    proc = run_cli(["run", STRIP, "--out", tmp_path / "o", "--set", "analysis.modes.modes=0"], check=False)
    assert proc.returncode == 2, proc.stderr
    assert "strip_pretension_modes.toml: analysis.modes.modes:" in proc.stderr, proc.stderr
    assert not (tmp_path / "o").exists()
    bad = tmp_path / "bad.toml"
    bad.write_text(STRIP.read_text().replace('analysis = "pretension"', 'analysis = "nosuch"'))
    proc = run_cli(["run", bad, "--out", tmp_path / "o"], check=False)
    assert proc.returncode == 2 and "bad.toml: load[0].analysis: no [[analysis]] named 'nosuch'" in proc.stderr
    # a buckling analysis after a preload with no loads of its own: no pattern to scale
    raw = tomllib.loads(STRIP.read_text())
    raw["analysis"][1] = {"name": "buckle", "type": "buckling"}
    (tmp_path / "nopattern.toml").write_text(tomli_w.dumps(raw))
    proc = run_cli(["run", tmp_path / "nopattern.toml", "--out", tmp_path / "o"], check=False)
    assert proc.returncode == 2 and "analysis.buckle: a buckling analysis needs loads of its own" in proc.stderr, \
        proc.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.mpi
def test_a_sequence_on_one_and_two_ranks_agrees(tmp_path):
    """The pretension's history and the modes on 2 ranks as on 1 (1e-10)."""
    run_cli(["run", STRIP, "--out", tmp_path / "n1", "--quiet"])
    run_cli(["run", STRIP, "--out", tmp_path / "n2", "--quiet"], ranks=2)
    h1, h2 = read_history(tmp_path / "n1" / "pretension"), read_history(tmp_path / "n2" / "pretension")
    assert abs(h1["stretch"][-1] - h2["stretch"][-1]) < 1e-10 * abs(h1["stretch"][-1])
    assert np.allclose(omegas(tmp_path / "n1" / "modes"), omegas(tmp_path / "n2" / "modes"), rtol=1e-10, atol=0)


def test_a_static_preload_then_dynamics_starts_at_rest_in_equilibrium(tmp_path):
    """The pretension, then 100 steps of dynamics with no new load: the strip starts where
    the pretension left it (the stretch), at rest, the tension kept at its value: it stays
    there to 1e-7 of the stretch (measured 2e-8: the start is the static equilibrium, to the
    pretension's Newton tolerance of 1e-10 of the forces, whose imbalance moves the strip by
    that share of its stretch, and the membrane's round-off); no sideways motion (1e-12)."""
    raw = tomllib.loads(STRIP.read_text())
    raw["analysis"][1] = {"name": "hold", "type": "dynamic", "dt": 1e-4, "t_end": 1e-2}
    raw["output"] = {"every": 50}
    scene = tmp_path / "hold.toml"
    scene.write_text(tomli_w.dumps(raw))
    run_cli(["run", scene, "--out", tmp_path / "o", "--quiet"])
    pre, hold = read_history(tmp_path / "o" / "pretension"), read_history(tmp_path / "o" / "hold")
    stretch = pre["stretch"][-1]
    assert len(hold["stretch"]) == 100
    assert np.abs(np.asarray(hold["stretch"]) - stretch).max() < 1e-7 * stretch
    assert np.abs(np.asarray(hold["w_mid"])).max() < 1e-12


def test_dynamics_in_two_analyses_continues_the_motion(tmp_path):
    """§5.3's suddenly loaded cantilever (12 x 6) over 0.02 s, then on for another 0.02 s in
    a second dynamic analysis (positions, velocities carried; the accelerations restarted
    from the equations of motion): the tip's path against one analysis over 0.04 s within
    1e-5 of its swing (measured 1.8e-6: the restart of generalized-α's acceleration variable,
    a perturbation of O(dt²) that the numerical damping then removes)."""
    raw = tomllib.loads((RUNS / "li2021_5_3_cantilever_elastic.toml").read_text())
    raw["body"][0]["divisions"] = [12, 6]
    raw["output"] = {"every": 1000}
    raw["probe"] = [p for p in raw["probe"] if p["name"] in ("vA", "velA")]
    one = dict(raw, analysis=dict(raw["analysis"], t_end=0.04))
    (tmp_path / "one.toml").write_text(tomli_w.dumps(one))
    first = dict(raw["analysis"], name="first", t_end=0.02)
    two = dict(raw, analysis=[first, dict(first, name="second")])
    (tmp_path / "two.toml").write_text(tomli_w.dumps(two))
    run_cli(["run", tmp_path / "one.toml", "--out", tmp_path / "a", "--quiet"])
    run_cli(["run", tmp_path / "two.toml", "--out", tmp_path / "b", "--quiet"])
    a = read_history(tmp_path / "a")
    b1, b2 = read_history(tmp_path / "b" / "first"), read_history(tmp_path / "b" / "second")
    # the second analysis' row 0 is the state the first left: its last row's values exactly
    start = read_history(tmp_path / "b" / "second", start=True)
    assert start["step"][0] == 0 and start["iterations"][0] == 0
    assert start["vA"][0] == b1["vA"][-1] and start["velA"][0] == b1["velA"][-1]
    joined = np.concatenate([b1["vA"], b2["vA"]])
    swing = np.ptp(a["vA"])
    assert len(joined) == len(a["vA"])
    assert np.abs(joined - np.asarray(a["vA"])).max() < 1e-5 * swing, np.abs(joined - np.asarray(a["vA"])).max() / swing
