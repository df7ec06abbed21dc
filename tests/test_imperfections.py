"""Imperfections from a buckling mode ([[imperfection]], model.py): the reference geometry
perturbed by a mode of a modal or buckling analysis, from its results folder or from an
analysis of the same sequence; against the imperfect column's amplification."""
import csv
import json
import math
import tomllib

import numpy as np
import pytest
import tomli_w

from conftest import RUNS, read_history, run_cli

STRIP = RUNS / "strip_pretension_modes.toml"
EI, L, N_STRIP = 2.1e11 * 0.05 * 0.01 ** 3 / 12, 1.0, 48


def _column(tmp_path, amplitude, load_ratio, sequence=True):
    """The pinned strip of runs/strip_pretension_modes.toml as a column: its buckling under
    an end compression P_E (the pattern), then a static compression r P_E of the geometry
    perturbed by the first buckling mode (a sin(πx/L) of amplitude a); or the same from the
    buckling analysis' folder (sequence False: one analysis, [[imperfection]] from = ...)."""
    raw = tomllib.loads(STRIP.read_text())
    P_E = math.pi ** 2 * EI / L ** 2
    raw["load"] = [{"type": "line_force", "at": ["strip:u=1"], "value": [-P_E / 0.05, 0.0, 0.0], "analysis": "buckle"},
                   {"type": "line_force", "at": ["strip:u=1"], "value": [-load_ratio * P_E / 0.05, 0.0, 0.0],
                    "analysis": "compress"}]
    raw["analysis"] = [{"name": "buckle", "type": "buckling", "modes": 1},
                       {"name": "compress", "type": "static", "steps": 8, "tolerance": 1e-10}]
    raw["imperfection"] = [{"analysis": "buckle", "mode": 1, "amplitude": amplitude}]
    scene = tmp_path / f"column_{amplitude:g}.toml"
    scene.write_text(tomli_w.dumps(raw))
    return scene


def test_an_imperfect_column_amplifies_its_imperfection(tmp_path):
    """A pinned column with an initial bow a sin(πx/L) (the first buckling mode, scaled to
    a), compressed to P: the midspan deflection grows as w = a (P/P_cr) / (1 - P/P_cr)
    (Timoshenko & Gere §1.11), P_cr the column's own buckling load (its buckling analysis in
    the same sequence: 1.0000095 P_E).  At every load step up to 0.8 P_cr, a = L/1000: within
    1e-3 (measured 1.7e-5 at 0.1 P_cr growing to 1.9e-4 at 0.8 P_cr, where w = 4a = L/250:
    the geometric nonlinearity the linear amplification leaves out).  The folder's run.json
    lists both analyses, each exit 0."""
    a = 1e-3
    out = tmp_path / "o"
    run_cli(["run", _column(tmp_path, a, 0.8), "--out", out, "--quiet"])
    with open(out / "buckle" / "buckling.csv") as f:
        lam = float(next(csv.DictReader(f))["load_factor"])
    h = read_history(out / "compress")
    for k in range(len(h["w_mid"])):
        r = 0.8 * h["load_factor"][k] / lam
        expected = a * r / (1 - r)
        assert abs(abs(h["w_mid"][k]) - expected) < 1e-3 * expected, (k, h["w_mid"][k], expected)
    run = json.loads((out / "run.json").read_text())
    assert [(a["name"], a["exit_status"]) for a in run["sequence"]] == [("buckle", 0), ("compress", 0)]


def test_an_imperfection_from_a_results_folder_equals_the_one_from_the_sequence(tmp_path):
    """The buckling analysis run alone writes modes.h5; a static scene with [[imperfection]]
    from = that folder ends where the sequence's second analysis ends (1e-12: the same
    geometry); a wrong mode number, a folder without modes or another mesh's modes are
    refused naming the key."""
    run_cli(["run", _column(tmp_path, 1e-3, 0.8), "--out", tmp_path / "seq", "--quiet"])
    raw = tomllib.loads(_column(tmp_path, 1e-3, 0.8).read_text())
    buckle = dict(raw, analysis=dict(raw["analysis"][0]), load=[dict(raw["load"][0])])
    del buckle["analysis"]["name"], buckle["load"][0]["analysis"], buckle["imperfection"]
    (tmp_path / "buckle.toml").write_text(tomli_w.dumps(buckle))
    run_cli(["run", tmp_path / "buckle.toml", "--out", tmp_path / "modes", "--quiet"])
    compress = dict(raw, analysis=dict(raw["analysis"][1]), load=[dict(raw["load"][1])],
                    imperfection=[{"from": "modes", "mode": 1, "amplitude": 1e-3}])
    del compress["analysis"]["name"], compress["load"][0]["analysis"]
    (tmp_path / "compress.toml").write_text(tomli_w.dumps(compress))
    run_cli(["run", tmp_path / "compress.toml", "--out", tmp_path / "alone", "--quiet"])
    a, b = read_history(tmp_path / "alone"), read_history(tmp_path / "seq" / "compress")
    assert np.abs(np.asarray(a["w_mid"]) - np.asarray(b["w_mid"])).max() < 1e-12
    for override, key in (("imperfection.0.mode=3", "imperfection[0].mode"),
                          ("imperfection.0.from=nowhere", "imperfection[0].from"),
                          ("body.strip.divisions=[24,1]", "imperfection[0].from")):
        proc = run_cli(["run", tmp_path / "compress.toml", "--out", tmp_path / "x", "--set", override], check=False)
        assert proc.returncode == 2 and f"compress.toml: {key}:" in proc.stderr, (override, proc.stderr)


def test_buckling_then_an_arc_length_through_the_imperfect_path(tmp_path):
    """The standard workflow in one scene: linear buckling, its first mode as the imperfection
    (a = L/1000), then the arc length (no step settings) on the imperfect column up to
    0.9 P_cr: every increment on the amplification curve w = a r/(1 - r) within 2e-3
    (measured 1e-5 to 5.1e-4, the largest at 0.9 P_cr where w = 9a: the geometric
    nonlinearity), the stop load factor landed on."""
    raw = tomllib.loads(_column(tmp_path, 1e-3, 0.9).read_text())
    raw["analysis"][1] = {"name": "compress", "type": "arclength"}
    scene = tmp_path / "riks.toml"
    scene.write_text(tomli_w.dumps(raw))
    run_cli(["run", scene, "--out", tmp_path / "o", "--quiet"])
    with open(tmp_path / "o" / "buckle" / "buckling.csv") as f:
        lam = float(next(csv.DictReader(f))["load_factor"])
    h = read_history(tmp_path / "o" / "compress")
    r = 0.9 * np.asarray(h["load_factor"]) / lam
    expected = 1e-3 * r / (1 - r)
    assert np.all(np.abs(np.abs(np.asarray(h["w_mid"])) - expected) < 2e-3 * expected)
    assert h["load_factor"][-1] == pytest.approx(1.0, abs=1e-9) and len(r) > 10
