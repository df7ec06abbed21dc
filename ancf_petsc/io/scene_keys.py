"""Every key of a scene's tables outside [analysis], declared once: its default, what it
takes (the Check of its value, where it has one) and what it means.  The scene reader
(io/scene.py) takes each table's allowed keys, the defaults it fills in and the checks of
each value from here; the documentation's scene-key pages are generated from here
(docs/_ext/ancf_docs.py).  [analysis]'s keys are declared with the settings they fill
(solvers/settings.py).  What a Check cannot say (one key against another: an outer radius
beyond the inner, a selector's body, a model's layers) io/scene.py checks, naming the key."""
from dataclasses import dataclass
from typing import Any, Optional

from ..geometry.patches import SURFACE_DEFAULTS

__all__ = ["Check", "REQUIRED", "SceneKey", "TABLES", "check", "default", "keys", "table"]


class _Required:
    def __repr__(self) -> str:
        return "required"


REQUIRED: Any = _Required()         # the key has no default: the table must give it
ABSENT = None                       # the key has no default and may be left out


@dataclass(frozen=True)
class Check:
    """What a value must be: a number (an integer) within bounds, a string of a set, true or
    false, or a list of `length` numbers each within the bounds."""
    kind: str                               # "number" | "string" | "bool" | "vector"
    lo: Optional[float] = None
    hi: Optional[float] = None
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False
    choices: tuple[str, ...] = ()
    length: int = 0

    def bounds(self) -> str:
        parts = []
        if self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '≥'} {self.lo:g}")
        if self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '≤'} {self.hi:g}")
        return ", ".join(parts)

    def describe(self) -> str:
        if self.kind == "string":
            return " or ".join(f'"{c}"' for c in self.choices) if self.choices else "string"
        if self.kind == "bool":
            return "true or false"
        what = "integer" if self.integer else "number"
        if self.kind == "vector":
            what = f"{self.length} {what}s"
        return f"{what} {self.bounds()}".strip()


def _number(lo: Optional[float] = None, hi: Optional[float] = None, *, lo_open: bool = False,
            hi_open: bool = False, integer: bool = False) -> Check:
    return Check("number", lo, hi, lo_open, hi_open, integer)


def _vector(length: int, lo: Optional[float] = None, *, lo_open: bool = False, integer: bool = False) -> Check:
    return Check("vector", lo, None, lo_open, False, integer, (), length)


def _choice(*choices: str) -> Check:
    return Check("string", choices=choices)


_POSITIVE = _number(0.0, lo_open=True)
_NOT_NEGATIVE = _number(0.0)
_POINT = _vector(3)
_PAIR = _vector(2)
_STRING = Check("string")
_BOOL = Check("bool")


@dataclass(frozen=True)
class SceneKey:
    name: str
    default: Any
    takes: str                              # what it takes, in words (beside the check's own words)
    doc: str
    check: Optional[Check] = None

    def described(self) -> str:
        """What it takes: the check's words, then the rest in words."""
        if self.check is None:
            return self.takes
        return f"{self.check.describe()}; {self.takes}" if self.takes else self.check.describe()


def _k(name: str, default: Any, takes: str, doc: str, check: Optional[Check] = None) -> SceneKey:
    return SceneKey(name, default, takes, doc, check)


_GEOMETRY = "geometry of the surface: only the keys of the body's `surface` (see below)"

TABLES: dict[str, tuple[SceneKey, ...]] = {
    "top": (
        _k("title", "", "string", "free text, kept in run.json"),
        _k("body", REQUIRED, "array of tables", "the bodies, shells and rigid ones ([[body]], at least one)"),
        _k("material", {}, "table of tables", "materials by name ([material.NAME])"),
        _k("fix", [], "array of tables", "held coordinates ([[fix]])"),
        _k("prescribe", [], "array of tables", "coordinates moved with the load factor ([[prescribe]], statics)"),
        _k("load", [], "array of tables", "loads ([[load]])"),
        _k("joint", [], "array of tables", "joints of shell nodes to the ground or a rigid body, and of rigid bodies "
                                           "([[joint]])"),
        _k("seam", [], "array of tables", "edges joined into one ([[seam]])"),
        _k("symmetry", [], "array of tables", "symmetry planes through edges ([[symmetry]])"),
        _k("imperfection", [], "array of tables", "the reference geometry perturbed by modes ([[imperfection]])"),
        _k("analysis", {}, "table", "the analysis ([analysis]; its keys are on their own page), or several "
                                    "([[analysis]] tables with names: a sequence)"),
        _k("petsc", {}, "table", "PETSc options without the dash; the command line overrides them"),
        _k("probe", [], "array of tables", "history.csv's columns ([[probe]])"),
        _k("output", {}, "table", "what is written when ([output])"),
    ),
    "shell": (
        _k("name", REQUIRED, "string without ':'", "the body's name (selectors say BODY:...; `--set body.NAME.key`)"),
        _k("type", "shell", "", "a shell body (the keys below) or a rigid one (its own table)", _choice("shell", "rigid")),
        _k("surface", REQUIRED, "", "the reference surface", _choice("rectangle", "cylinder", "sphere", "annulus", "grid")),
        _k("lengths", ABSENT, "[Lx, Ly]", "rectangle: the side lengths (u along x, v along y)", _vector(2, 0.0, lo_open=True)),
        _k("origin", SURFACE_DEFAULTS["rectangle"]["origin"], "[x, y, z]", "rectangle: its corner u = v = 0", _POINT),
        _k("radius", ABSENT, "", "cylinder, sphere: the radius", _POSITIVE),
        _k("length", ABSENT, "", "cylinder: its length along the axis", _POSITIVE),
        _k("axis", SURFACE_DEFAULTS["cylinder"]["axis"], "", "cylinder: its axis", _choice("x", "y", "z")),
        _k("angles", ABSENT, "[deg0, deg1] increasing, at most 360 apart",
           f"cylinder: the angle range, default {SURFACE_DEFAULTS['cylinder']['angles']}, angle 0 on +x (axis x: on "
           f"+y); annulus: default {SURFACE_DEFAULTS['annulus']['angles']}", _PAIR),
        _k("axial", ABSENT, "[s0, s1] increasing", "cylinder: the axial range, default [0, length]", _PAIR),
        _k("polar", ABSENT, "[deg0, deg1] increasing, in [0, 180]", "sphere: the polar range from +z (it must avoid the poles)", _vector(2, 0.0)),
        _k("azimuth", ABSENT, "[deg0, deg1] increasing, at most 360 apart", "sphere: the azimuth range from +x", _PAIR),
        _k("inner_radius", ABSENT, "", "annulus: its inner radius (u runs from it outwards)", _POSITIVE),
        _k("outer_radius", ABSENT, "and above inner_radius", "annulus: its outer radius", _POSITIVE),
        _k("points", ABSENT, "file name", "grid: a structured grid of points read with meshio (relative to the scene "
                                          "file), the spline surface through them", _STRING),
        _k("grid_shape", ABSENT, "[n_u, n_v]", "grid: the points along u and v, for bare points in grid "
                                                   "order (u fastest)", _vector(2, 2, integer=True)),
        _k("divisions", REQUIRED, "[nu, nv]", "elements along u and v", _vector(2, 1, integer=True)),
        _k("thickness", REQUIRED, "", "the shell's thickness", _POSITIVE),
        _k("material", REQUIRED, "a name of [material]", "its material"),
        _k("thickness_points", 0, "not 1",
           "0: closed-form elastic resultants (no layers); n >= 2: Gauss–Legendre layers with the material law "
           "(needed by j2 on 3-D bodies); 1 is refused (no bending stiffness)", _number(0, 21, integer=True)),
        _k("inplane_points", 3, "", "Gauss points per direction in the element", _number(2, 8, integer=True)),
        _k("dimension", 3, "", "2: an in-plane plane-stress membrane in the plane z = 0 (rectangle or annulus, "
                                     "six unknowns per node)", _number(2, 3, integer=True)),
        _k("periodic", [], '"u", "v" or ["u", "v"]', "the surface closes in that parameter: its last node row is its "
                                                     "first"),
        _k("velocity", ABSENT, "[vx, vy, vz]", "dynamics: the initial velocity of a rigid motion v + ω × (r - c) "
                                               "(default: that of the rigid body it is jointed to, else rest)", _POINT),
        _k("angular_velocity", ABSENT, "[wx, wy, wz]", "dynamics: the ω of that initial rigid motion", _POINT),
        _k("about", ABSENT, "[x, y, z]", "dynamics: the point c of that initial rigid motion (default the origin)", _POINT),
        _k("velocity_file", ABSENT, "file name", "dynamics: the initial velocity field from a CSV file (relative to the "
                                                "scene file): a header, then a row per node of the body, `x, y, z, vx, "
                                                "vy, vz` at its reference position (the slopes' rates from the nodal "
                                                "velocities along the node grid, second order) or with `vux, vuy, vuz, "
                                                "vvx, vvy, vvz` (ṙ_u, ṙ_v given); instead of velocity and "
                                                "angular_velocity", _STRING),
    ),
    "rigid": (
        _k("name", REQUIRED, "string without ':'", "the body's name"),
        _k("type", REQUIRED, "", "a rigid body in natural coordinates (dynamics)", _choice("rigid")),
        _k("mass", REQUIRED, "", "its mass", _POSITIVE),
        _k("inertia", REQUIRED, "3x3, symmetric, a body's principal moments",
           "the inertia tensor about the centre of mass in body axes"),
        _k("position", [0.0, 0.0, 0.0], "[x, y, z]", "its centre of mass; the body axes start parallel to x, y, z", _POINT),
        _k("velocity", [0.0, 0.0, 0.0], "[vx, vy, vz]", "initial velocity of the centre", _POINT),
        _k("angular_velocity", [0.0, 0.0, 0.0], "[wx, wy, wz]", "initial angular velocity, global axes", _POINT),
        _k("size", ABSENT, "[a, b, c]", "the edges of the box that draws it in fields.xdmf (default: for a diagonal "
                                            "inertia, the box of the same mass and second moments)", _vector(3, 0.0, lo_open=True)),
    ),
    "material": (
        _k("model", "elastic", "", "linear elastic, or plane-stress von Mises plasticity with linear "
                                                    "isotropic hardening", _choice("elastic", "j2")),
        _k("E", REQUIRED, "", "Young's modulus", _POSITIVE),
        _k("nu", REQUIRED, "", "Poisson's ratio", _number(-1.0, 0.5, lo_open=True, hi_open=True)),
        _k("density", 0.0, "", "mass density (gravity, dynamics: > 0 there)", _NOT_NEGATIVE),
        _k("yield_stress", ABSENT, "", "j2: the initial yield stress (required)", _POSITIVE),
        _k("hardening", 0.0, "", "j2: the linear isotropic hardening modulus (0: perfect plasticity)", _NOT_NEGATIVE),
        _k("return_mapping", "exact", "", "j2: the closed-form return (Simo–Taylor) or Gerstmayr's approximate "
                                        "flow rule", _choice("exact", "gerstmayr")),
    ),
    "fix": (
        _k("at", REQUIRED, "selectors", "the nodes (or a rigid body's name: the whole body)"),
        _k("coords", ["r"], "r, r_u, r_v or components (r.x, r_v.z ...)", "the coordinates held at their reference "
                                                                         "values (none for a rigid body: held whole)"),
    ),
    "prescribe": (
        _k("at", REQUIRED, "selectors", "the nodes"),
        _k("coords", REQUIRED, "r, r_u, r_v or components", "the coordinates moved"),
        _k("value", REQUIRED, "", "their displacement at load factor 1 (displacement = load factor × value)", _number()),
    ),
    "load": (
        _k("type", REQUIRED, "", "the kind of load",
           _choice("force", "line_force", "edge_moment", "pressure", "gravity", "moment")),
        _k("at", ABSENT, "selectors", "the nodes (force), an edge (line_force, edge_moment), a surface (pressure: "
                                      "BODY:all or BODY:cells(i0:i1,j0:j1)); none for gravity and moment"),
        _k("value", REQUIRED, "[x, y, z] (pressure: a number)",
           "force per node, per unit length, moment per unit length, force per area along the normal r_u × r_v "
           "(pressure), acceleration, or moment vector (global axes)"),
        _k("follower", True, "", "pressure: normal to the deformed surface (true, with its load "
                                              "stiffness) or to the reference surface (false)", _BOOL),
        _k("body", ABSENT, "a rigid body's name", "moment: the body it acts on"),
        _k("time_function", "constant", '"constant", "ramp(T)", "pulse(T)", "smooth(T)", "smoothstep(T)", "sin(ω)", '
                                        '{ table = [[t, f], ...] } or { file = "amp.csv" }',
           "the load's history: of the time (dynamics) or of the load factor (statics; \"constant\": λ itself); "
           "not for the arc length"),
        _k("analysis", ABSENT, "an [[analysis]] name", "a sequence of analyses: the one the load starts in (default "
                                                     "the first); it acts there and is kept, at the value it reached, "
                                                     "in every later analysis"),
    ),
    "joint": (
        _k("type", REQUIRED, "",
           "positions tied; positions and slopes; (hinge, an edge) positions and the slopes along the edge, the "
           "edge free to turn about itself; (revolute, a rigid body) a point of the body held, the body turning "
           "about an axis through it; (prismatic, a rigid body) the body sliding along an axis without turning; "
           "(distance, a rigid body) a massless rod between a point of the body and one of `to`",
           _choice("spherical", "clamp", "hinge", "revolute", "prismatic", "distance")),
        _k("at", ABSENT, "selectors", "the shell nodes (not for revolute)"),
        _k("to", "ground", '"ground" or a rigid body\'s name', "what they are tied to"),
        _k("body", ABSENT, "a rigid body's name", "revolute, prismatic, distance: the body"),
        _k("point", ABSENT, "[x, y, z]", "revolute, prismatic: a point of the body on the axis; distance: the rod's "
                                       "end on the body (reference configuration)", _POINT),
        _k("axis", ABSENT, "[ax, ay, az]", "revolute, prismatic: the axis' direction (global axes)", _POINT),
        _k("to_point", ABSENT, "[x, y, z]", "distance: the rod's other end, on `to` (a rigid body, or a fixed point "
                                          "of the ground); the rod's length is the distance in the reference "
                                          "configuration", _POINT),
    ),
    "symmetry": (
        _k("at", REQUIRED, "edge selectors", "the edges on the plane (BODY:u=0 ...)"),
        _k("plane", ABSENT, '"x=c", "y=c" or "z=c"', "the plane (or point and normal)"),
        _k("point", ABSENT, "[x, y, z]", "a point of the plane (with normal)", _POINT),
        _k("normal", ABSENT, "[nx, ny, nz] along x, y or z", "the plane's normal (with point)", _POINT),
    ),
    "seam": (
        _k("edges", REQUIRED, "two edge selectors", "two edges (of two bodies or of one) joined: their nodes merged"),
    ),
    "imperfection": (
        _k("from", ABSENT, "a results folder", "the folder of a modal or buckling analysis (its modes.h5), relative "
                                              "to the scene file"),
        _k("analysis", ABSENT, "an [[analysis]] name", "a sequence: the modal or buckling analysis of the same scene "
                                                     "whose mode perturbs the analyses after it (instead of from)"),
        _k("mode", 1, "", "which mode (1: the lowest)", _number(1, integer=True)),
        _k("amplitude", REQUIRED, "a length", "the largest displacement of the shells' nodes in the perturbation "
                                             "(the sign flips the mode)", _number()),
    ),
    "probe": (
        _k("name", REQUIRED, "string", "the history.csv column"),
        _k("at", ABSENT, "selectors or body names", "where (default: every body)"),
        _k("quantity", REQUIRED, "a quantity (scene reference)", "what is measured"),
    ),
    "output": (
        _k("every", 1, "", "field output every n-th step (and at the last)", _number(1, integer=True)),
        _k("stages", ABSENT, "{ probe = NAME, values = [...] }", "arc length: field output where the probe first "
                                                                 "reaches each value"),
        _k("checkpoint_interval", 2.0, "seconds", "dynamics: the least wall time between two restart checkpoints "
                                                       "(0: at every field step)", _NOT_NEGATIVE),
        _k("flush_interval", 1.0, "seconds", "the least wall time between two publications of fields.h5 (0: at "
                                             "every field step)", _NOT_NEGATIVE),
    ),
}


def table(name: str) -> tuple[SceneKey, ...]:
    return TABLES[name]


def keys(name: str) -> set[str]:
    """The keys a table may hold."""
    return {k.name for k in TABLES[name]}


def check(name: str, key: str) -> Check:
    """The check of a key's value (a KeyError for a key checked by its table's own rule)."""
    found = next(k.check for k in TABLES[name] if k.name == key)
    if found is None:
        raise KeyError(f"{name}.{key} has no declared check: its table's reader checks it")
    return found


def default(name: str, key: str) -> Any:
    """A key's default, filled in by the reader when the table leaves it out."""
    value = next(k.default for k in TABLES[name] if k.name == key)
    if value is REQUIRED:
        raise KeyError(f"{name}.{key} is required: it has no default")
    return value
