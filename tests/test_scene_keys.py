"""The scene's keys outside [analysis] are declared once (io/scene_keys.py): the reader takes
each table's keys and the defaults it fills in from there, and the docs' scene-key page is
generated from there (docs/_ext/ancf_docs.py)."""
import importlib.util

import pytest

from ancf_petsc.io import scene_keys as sk
from ancf_petsc.io.scene import SceneError, coordinate_offsets, validate, _Ctx
from conftest import ROOT

MINIMAL = {
    "title": None,
    "material": {"m": {"E": 1.0e6, "nu": 0.3}, "p": {"model": "j2", "E": 1.0e6, "nu": 0.3, "yield_stress": 1e3,
                                                      "density": 1.0}},
    "body": [{"name": "s", "surface": "rectangle", "lengths": [1.0, 1.0], "divisions": [2, 2], "thickness": 0.01,
              "material": "p", "thickness_points": 3},
             {"name": "r", "type": "rigid", "mass": 1.0, "inertia": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}],
    "fix": [{"at": ["s:u=0"]}],
    "joint": [{"type": "spherical", "at": ["s:u=1"]}],
    "load": [{"type": "gravity", "value": [0.0, 0.0, -9.81]}],
    "analysis": {"type": "dynamic", "dt": 1e-3, "t_end": 1e-2},
}


def _minimal():
    import copy
    raw = copy.deepcopy(MINIMAL)
    raw.pop("title")
    return raw


def test_the_reader_fills_in_the_declared_defaults():
    scene = validate(_minimal(), "minimal.toml")
    shell, rigid = scene["body"]
    for key in ("type", "inplane_points", "dimension", "periodic"):
        assert shell[key] == sk.default("shell", key), key
    for key in ("position", "velocity", "angular_velocity"):
        assert rigid[key] == sk.default("rigid", key), key
    assert scene["material"]["m"]["model"] == sk.default("material", "model")
    assert scene["material"]["m"]["density"] == sk.default("material", "density")
    for key in ("hardening", "return_mapping"):
        assert scene["material"]["p"][key] == sk.default("material", key), key
    assert scene["fix"][0]["coords"] == coordinate_offsets(_Ctx("x"), "fix", sk.default("fix", "coords"))
    assert scene["load"][0]["time_function"] == sk.default("load", "time_function")
    assert scene["joint"][0]["to"] == sk.default("joint", "to")
    for key in ("every", "flush_interval", "checkpoint_interval"):
        assert scene["output"][key] == sk.default("output", key), key
    assert scene["title"] == sk.default("top", "title")


@pytest.mark.parametrize("where", ["top", "shell", "rigid", "material", "fix", "load", "joint", "output"])
def test_a_key_not_declared_is_refused_by_name(where):
    raw = _minimal()
    target = {"top": raw, "shell": raw["body"][0], "rigid": raw["body"][1], "material": raw["material"]["m"],
              "fix": raw["fix"][0], "load": raw["load"][0], "joint": raw["joint"][0],
              "output": raw.setdefault("output", {})}[where]
    target["colour"] = 1
    with pytest.raises(SceneError, match=r"colour"):
        validate(raw, "minimal.toml")


def test_required_keys_have_no_default_and_every_table_is_documented():
    with pytest.raises(KeyError, match="required"):
        sk.default("shell", "thickness")
    spec = importlib.util.spec_from_file_location("ancf_docs", ROOT / "docs" / "_ext" / "ancf_docs.py")
    docs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(docs)
    page = docs.scene_keys_page()
    for name, table in sk.TABLES.items():
        for key in table:
            assert f"| `{key.name}` |" in page, (name, key.name)
