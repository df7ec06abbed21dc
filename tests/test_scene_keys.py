"""The scene's keys outside [analysis] are declared once (io/scene_keys.py): the reader takes
each table's keys, the defaults it fills in and the checks of the values from there, and the
docs' scene-key page is generated from there (docs/_ext/ancf_docs.py)."""
import importlib.util
import re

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


# Where each checked key sits in a scene that is valid without it: (the table it joins, the
# path the reader names it by).  A shell's surface keys need a body of that surface.
_SURFACES = {
    "rectangle": {"lengths": [1.0, 1.0]},
    "cylinder": {"radius": 1.0, "length": 2.0},
    "sphere": {"radius": 1.0, "polar": [30.0, 90.0], "azimuth": [0.0, 90.0]},
    "annulus": {"inner_radius": 0.5, "outer_radius": 1.0},
    "grid": {"points": "points.vtk", "grid_shape": [3, 3]},
}
_SURFACE_OF = {"lengths": "rectangle", "origin": "rectangle", "radius": "cylinder", "length": "cylinder",
               "axis": "cylinder", "angles": "cylinder", "axial": "cylinder", "polar": "sphere",
               "azimuth": "sphere", "inner_radius": "annulus", "outer_radius": "annulus", "points": "grid",
               "grid_shape": "grid"}


_KEEP = object()      # _placed: leave the key as the valid scene has it (or leave it out)


def _placed(table, key, value):
    """A valid scene with table.key set to value, and the path the reader names it by."""
    raw = _minimal()
    if value is _KEEP and table != "shell":
        return raw, key
    if table == "shell":
        shell = raw["body"][0]
        if key in _SURFACE_OF:
            shell.pop("lengths")
            shell.update(surface=_SURFACE_OF[key], **_SURFACES[_SURFACE_OF[key]])
        if value is not _KEEP:
            shell[key] = value
        return raw, f"body.s.{key}"
    if table == "rigid":
        raw["body"][1][key] = value
        return raw, f"body.r.{key}"
    if table == "material":
        raw["material"]["p"][key] = value
        return raw, f"material.p.{key}"
    if table == "prescribe":
        raw["analysis"] = {"type": "static"}
        raw["prescribe"] = [{"at": ["s:u=1"], "coords": ["r.z"], key: value}]
        return raw, f"prescribe[0].{key}"
    if table == "load":
        raw["load"].append({"type": "pressure", "at": ["s:all"], "value": 1.0, key: value})
        return raw, f"load[1].{key}"
    if table == "joint":
        raw["joint"].append({"type": "revolute", "body": "r", "point": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0],
                             key: value})
        return raw, f"joint[1].{key}"
    if table == "symmetry":
        raw["fix"] = [{"at": ["s:u=1"]}]
        raw["symmetry"] = [{"at": ["s:u=0"], "point": [0.0, 0.0, 0.0], "normal": [1.0, 0.0, 0.0], key: value}]
        return raw, f"symmetry[0].{key}"
    if table == "imperfection":
        raw["imperfection"] = [{"from": "modes", "amplitude": 1e-3, key: value}]
        return raw, f"imperfection[0].{key}"
    if table == "output":
        raw["output"] = {key: value}
        return raw, f"output.{key}"
    raise AssertionError(f"no placement for {table}.{key}")


def _outside(c):
    """Values that break the check c: of another kind, and beyond each bound."""
    bad = [{"number": "x", "string": 7, "bool": "yes", "vector": "x"}[c.kind]]
    if c.kind == "string" and c.choices:
        bad.append("nonesuch")
    if c.kind in ("number", "vector"):
        edge = []
        if c.lo is not None:
            edge.append(c.lo if c.lo_open else c.lo - 1)
        if c.hi is not None:
            edge.append(c.hi if c.hi_open else c.hi + 1)
        if c.integer:
            edge.append((c.lo if c.lo is not None else 0) + 1.5)
        if c.kind == "vector":
            bad += [[v] * c.length for v in edge] + [[0] * (c.length + 1)]
        else:
            bad += edge
    return bad


_CHECKED = [(name, k) for name, table in sk.TABLES.items() for k in table if k.check is not None]


@pytest.mark.parametrize("name,declared", _CHECKED, ids=[f"{n}.{k.name}" for n, k in _CHECKED])
def test_the_reader_checks_each_value_as_declared(name, declared):
    """Every declared check is what the reader enforces: each value of another kind or
    beyond a bound is refused naming the key (the check is read from the declaration, so the
    docs' 'takes' column and the reader cannot disagree); and the scene is valid without it."""
    validate(_placed(name, declared.name, _KEEP)[0], "placed.toml")
    for value in _outside(declared.check):
        raw, path = _placed(name, declared.name, value)
        with pytest.raises(SceneError, match=re.escape(path) + r": "):
            validate(raw, "placed.toml")



def test_the_surfaces_the_reader_builds_are_the_declared_ones():
    from ancf_petsc.io.scene import SURFACE_KEYS, SURFACE_OPTIONAL
    assert set(SURFACE_KEYS) == set(SURFACE_OPTIONAL) == set(sk.check("shell", "surface").choices)
