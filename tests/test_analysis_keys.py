"""[analysis]'s keys are declared once, in solvers/settings.py (each field: its default, its
meaning, its check), and the scene reader validates them from there: the defaults a scene
gets are the settings classes' own, every bound and choice a field declares is enforced with
a message naming the key, and the reader knows no key the settings do not declare."""
import math
from dataclasses import replace

import pytest

from ancf_petsc.io.scene import ANALYSIS_KEYS, SceneError, validate
from ancf_petsc.solvers.settings import (ArcLengthSettings, BucklingSettings, DynamicSettings, ModalSettings,
                                         StaticSettings, key_specs)

BODY = {"body": [{"name": "p", "surface": "rectangle", "lengths": [1.0, 1.0], "divisions": [2, 2],
                  "thickness": 0.01, "material": "m"}],
        "material": {"m": {"E": 1e7, "nu": 0.3, "density": 1000.0}},
        "fix": [{"at": ["p:u=0"], "coords": ["r", "r_u", "r_v"]}]}
# the keys each analysis needs (the rest from the declarations)
GIVEN = {StaticSettings: {"type": "static"},
         ArcLengthSettings: {"type": "arclength", "arc_length": 0.1},
         DynamicSettings: {"type": "dynamic", "dt": 1e-3, "t_end": 1e-2},
         ModalSettings: {"type": "modal"}, BucklingSettings: {"type": "buckling"}}


def _settings(analysis):
    # (a buckling analysis needs a load to buckle under)
    load = {"load": [{"type": "force", "at": ["p:u=1"], "value": [-1.0, 0.0, 0.0]}]} \
        if analysis.get("type") == "buckling" else {}
    return validate({**BODY, **load, "analysis": analysis}, "t.toml")["analysis"]


@pytest.mark.parametrize("cls", list(GIVEN), ids=lambda c: c.__name__)
def test_the_defaults_a_scene_gets_are_the_declared_ones(cls):
    given = GIVEN[cls]
    got = _settings(dict(given))
    assert got == replace(cls(), **{k: v for k, v in given.items() if k != "type"})


def test_the_reader_knows_exactly_the_declared_keys():
    declared = {name for cls in GIVEN for name, _, _ in key_specs(cls)}
    assert ANALYSIS_KEYS == declared
    with pytest.raises(SceneError, match=r"t.toml: analysis.nosuch: unknown key"):
        _settings({"type": "static", "nosuch": 1})


def _violations(spec):
    """Values just outside what a key declares, with the message the reader gives."""
    if spec.kind == "string" and spec.choices:
        yield "nosuch", "must be one of"
    if spec.kind == "bool":
        yield 1, "must be true or false"
    if spec.kind == "number":
        yield ("x", "must be an integer") if spec.integer else ("x", "must be a finite number")
        if spec.integer:
            yield 1.5, "must be an integer"
        if spec.lo is not None:
            yield (spec.lo if spec.lo_open else (spec.lo - 1 if spec.integer else spec.lo - 1e-3)), "must be >"
        if spec.hi is not None:
            yield (spec.hi if spec.hi_open else spec.hi + 1e-3), "must be <"
        if not spec.integer:
            yield math.inf, "must be a finite number"


CASES = [(cls, name, value, message) for cls in GIVEN for name, _, spec in key_specs(cls)
         if name != "type" for value, message in _violations(spec)]


@pytest.mark.parametrize("cls, name, value, message", CASES,
                         ids=[f"{c.__name__}.{n}={v!r}" for c, n, v, _ in CASES])
def test_every_declared_check_is_enforced_naming_the_key(cls, name, value, message):
    analysis = {**GIVEN[cls], name: value}
    if cls is ArcLengthSettings and name == "initial_load_factor":
        del analysis["arc_length"]            # exactly one of the two
    with pytest.raises(SceneError, match=rf"t.toml: analysis\.{name}: {message}"):
        _settings(analysis)
