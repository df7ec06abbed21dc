"""Every key of a scene's tables outside [analysis], declared once: its default, what it
takes and what it means.  The scene reader (io/scene.py) takes each table's allowed keys and
the defaults it fills in from here; the documentation's scene-key pages are generated from
here (docs/_ext/ancf_docs.py).  [analysis]'s keys are declared with the settings they fill
(solvers/settings.py).  The checks of a value beyond its kind stay in io/scene.py, which names
the key in every message."""
from dataclasses import dataclass
from typing import Any

from ..geometry.patches import SURFACE_DEFAULTS

__all__ = ["REQUIRED", "SceneKey", "TABLES", "default", "keys", "table"]


class _Required:
    def __repr__(self) -> str:
        return "required"


REQUIRED: Any = _Required()         # the key has no default: the table must give it
ABSENT = None                       # the key has no default and may be left out


@dataclass(frozen=True)
class SceneKey:
    name: str
    default: Any
    takes: str
    doc: str


def _k(name: str, default: Any, takes: str, doc: str) -> SceneKey:
    return SceneKey(name, default, takes, doc)


_GEOMETRY = "geometry of the surface: only the keys of the body's `surface` (see below)"

TABLES: dict[str, tuple[SceneKey, ...]] = {
    "top": (
        _k("title", "", "string", "free text, kept in run.json"),
        _k("body", REQUIRED, "array of tables", "the bodies, shells and rigid ones ([[body]], at least one)"),
        _k("material", {}, "table of tables", "materials by name ([material.NAME])"),
        _k("fix", [], "array of tables", "held coordinates ([[fix]])"),
        _k("prescribe", [], "array of tables", "coordinates moved with the load factor ([[prescribe]], statics)"),
        _k("load", [], "array of tables", "loads ([[load]])"),
        _k("joint", [], "array of tables", "joints of shell nodes to the ground or a rigid body ([[joint]])"),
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
        _k("type", "shell", '"shell" or "rigid"', "a shell body (the keys below) or a rigid one (its own table)"),
        _k("surface", REQUIRED, '"rectangle", "cylinder", "sphere", "annulus" or "grid"', "the reference surface"),
        _k("lengths", ABSENT, "[Lx, Ly] > 0", "rectangle: the side lengths (u along x, v along y)"),
        _k("origin", SURFACE_DEFAULTS["rectangle"]["origin"], "[x, y, z]", "rectangle: its corner u = v = 0"),
        _k("radius", ABSENT, "number > 0", "cylinder, sphere: the radius"),
        _k("length", ABSENT, "number > 0", "cylinder: its length along the axis"),
        _k("axis", SURFACE_DEFAULTS["cylinder"]["axis"], '"x", "y" or "z"', "cylinder: its axis"),
        _k("angles", ABSENT, "[deg0, deg1] increasing, at most 360 apart",
           f"cylinder: the angle range, default {SURFACE_DEFAULTS['cylinder']['angles']}, angle 0 on +x (axis x: on "
           f"+y); annulus: default {SURFACE_DEFAULTS['annulus']['angles']}"),
        _k("axial", ABSENT, "[s0, s1] increasing", "cylinder: the axial range, default [0, length]"),
        _k("polar", ABSENT, "[deg0, deg1] in (0, 180)", "sphere: the polar range from +z (it must avoid the poles)"),
        _k("azimuth", ABSENT, "[deg0, deg1] increasing", "sphere: the azimuth range from +x"),
        _k("inner_radius", ABSENT, "number > 0", "annulus: its inner radius (u runs from it outwards)"),
        _k("outer_radius", ABSENT, "number > inner_radius", "annulus: its outer radius"),
        _k("points", ABSENT, "file name", "grid: a structured grid of points read with meshio (relative to the scene "
                                          "file), the spline surface through them"),
        _k("grid_shape", ABSENT, "[n_u, n_v] integers >= 2", "grid: the points along u and v, for bare points in grid "
                                                             "order (u fastest)"),
        _k("divisions", REQUIRED, "[nu, nv] integers >= 1", "elements along u and v"),
        _k("thickness", REQUIRED, "number > 0", "the shell's thickness"),
        _k("material", REQUIRED, "a name of [material]", "its material"),
        _k("thickness_points", 0, "integer 0 or 2..21",
           "0: closed-form elastic resultants (no layers); n >= 2: Gauss–Legendre layers with the material law "
           "(needed by j2 on 3-D bodies); 1 is refused (no bending stiffness)"),
        _k("inplane_points", 3, "integer 2..8", "Gauss points per direction in the element"),
        _k("dimension", 3, "2 or 3", "2: an in-plane plane-stress membrane in the plane z = 0 (rectangle or annulus, "
                                     "six unknowns per node)"),
        _k("periodic", [], '"u", "v" or ["u", "v"]', "the surface closes in that parameter: its last node row is its "
                                                     "first"),
        _k("velocity", ABSENT, "[vx, vy, vz]", "dynamics: the initial velocity of a rigid motion v + ω × (r - c) "
                                               "(default: that of the rigid body it is jointed to, else rest)"),
        _k("angular_velocity", ABSENT, "[wx, wy, wz]", "dynamics: the ω of that initial rigid motion"),
        _k("about", ABSENT, "[x, y, z]", "dynamics: the point c of that initial rigid motion (default the origin)"),
    ),
    "rigid": (
        _k("name", REQUIRED, "string without ':'", "the body's name"),
        _k("type", REQUIRED, '"rigid"', "a rigid body in natural coordinates (dynamics)"),
        _k("mass", REQUIRED, "number > 0", "its mass"),
        _k("inertia", REQUIRED, "3x3, symmetric, a body's principal moments",
           "the inertia tensor about the centre of mass in body axes"),
        _k("position", [0.0, 0.0, 0.0], "[x, y, z]", "its centre of mass; the body axes start parallel to x, y, z"),
        _k("velocity", [0.0, 0.0, 0.0], "[vx, vy, vz]", "initial velocity of the centre"),
        _k("angular_velocity", [0.0, 0.0, 0.0], "[wx, wy, wz]", "initial angular velocity, global axes"),
        _k("size", ABSENT, "[a, b, c] > 0", "the edges of the box that draws it in fields.xdmf (default: for a diagonal "
                                            "inertia, the box of the same mass and second moments)"),
    ),
    "material": (
        _k("model", "elastic", '"elastic" or "j2"', "linear elastic, or plane-stress von Mises plasticity with linear "
                                                    "isotropic hardening"),
        _k("E", REQUIRED, "number > 0", "Young's modulus"),
        _k("nu", REQUIRED, "-1 < ν < 0.5", "Poisson's ratio"),
        _k("density", 0.0, "number >= 0", "mass density (gravity, dynamics: > 0 there)"),
        _k("yield_stress", ABSENT, "number > 0", "j2: the initial yield stress (required)"),
        _k("hardening", 0.0, "number >= 0", "j2: the linear isotropic hardening modulus (0: perfect plasticity)"),
        _k("return_mapping", "exact", '"exact" or "gerstmayr"', "j2: the closed-form return (Simo–Taylor) or "
                                                                "Gerstmayr's approximate flow rule"),
    ),
    "fix": (
        _k("at", REQUIRED, "selectors", "the nodes (or a rigid body's name: the whole body)"),
        _k("coords", ["r"], "r, r_u, r_v or components (r.x, r_v.z ...)", "the coordinates held at their reference "
                                                                         "values (none for a rigid body: held whole)"),
    ),
    "prescribe": (
        _k("at", REQUIRED, "selectors", "the nodes"),
        _k("coords", REQUIRED, "r, r_u, r_v or components", "the coordinates moved"),
        _k("value", REQUIRED, "number", "their displacement at load factor 1 (displacement = load factor × value)"),
    ),
    "load": (
        _k("type", REQUIRED, '"force", "line_force", "edge_moment", "pressure", "gravity" or "moment"',
           "the kind of load"),
        _k("at", ABSENT, "selectors", "the nodes (force), an edge (line_force, edge_moment), a surface (pressure: "
                                      "BODY:all or BODY:cells(i0:i1,j0:j1)); none for gravity and moment"),
        _k("value", REQUIRED, "[x, y, z] (pressure: a number)",
           "force per node, per unit length, moment per unit length, force per area along the normal r_u × r_v "
           "(pressure), acceleration, or moment vector (global axes)"),
        _k("follower", True, "true or false", "pressure: normal to the deformed surface (true, with its load "
                                              "stiffness) or to the reference surface (false)"),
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
        _k("type", REQUIRED, '"spherical", "clamp", "hinge" or "revolute"',
           "positions tied; positions and slopes; (hinge, an edge) positions and the slopes along the edge, the "
           "edge free to turn about itself; (revolute, a rigid body) a point of the body held, the body turning "
           "about an axis through it"),
        _k("at", ABSENT, "selectors", "the shell nodes (not for revolute)"),
        _k("to", "ground", '"ground" or a rigid body\'s name', "what they are tied to"),
        _k("body", ABSENT, "a rigid body's name", "revolute: the body"),
        _k("point", ABSENT, "[x, y, z]", "revolute: the point of the body on the axis (reference configuration)"),
        _k("axis", ABSENT, "[ax, ay, az]", "revolute: the axis' direction (global axes)"),
    ),
    "symmetry": (
        _k("at", REQUIRED, "edge selectors", "the edges on the plane (BODY:u=0 ...)"),
        _k("plane", ABSENT, '"x=c", "y=c" or "z=c"', "the plane (or point and normal)"),
        _k("point", ABSENT, "[x, y, z]", "a point of the plane (with normal)"),
        _k("normal", ABSENT, "[nx, ny, nz] along x, y or z", "the plane's normal (with point)"),
    ),
    "seam": (
        _k("edges", REQUIRED, "two edge selectors", "two edges (of two bodies or of one) joined: their nodes merged"),
    ),
    "imperfection": (
        _k("from", ABSENT, "a results folder", "the folder of a modal or buckling analysis (its modes.h5), relative "
                                              "to the scene file"),
        _k("analysis", ABSENT, "an [[analysis]] name", "a sequence: the modal or buckling analysis of the same scene "
                                                     "whose mode perturbs the analyses after it (instead of from)"),
        _k("mode", 1, "integer >= 1", "which mode (1: the lowest)"),
        _k("amplitude", REQUIRED, "a length", "the largest displacement of the shells' nodes in the perturbation "
                                             "(the sign flips the mode)"),
    ),
    "probe": (
        _k("name", REQUIRED, "string", "the history.csv column"),
        _k("at", ABSENT, "selectors or body names", "where (default: every body)"),
        _k("quantity", REQUIRED, "a quantity (scene reference)", "what is measured"),
    ),
    "output": (
        _k("every", 1, "integer >= 1", "field output every n-th step (and at the last)"),
        _k("stages", ABSENT, "{ probe = NAME, values = [...] }", "arc length: field output where the probe first "
                                                                 "reaches each value"),
        _k("checkpoint_interval", 2.0, "seconds >= 0", "dynamics: the least wall time between two restart checkpoints "
                                                       "(0: at every field step)"),
        _k("flush_interval", 1.0, "seconds >= 0", "the least wall time between two publications of fields.h5 (0: at "
                                                  "every field step)"),
    ),
}


def table(name: str) -> tuple[SceneKey, ...]:
    return TABLES[name]


def keys(name: str) -> set[str]:
    """The keys a table may hold."""
    return {k.name for k in TABLES[name]}


def default(name: str, key: str) -> Any:
    """A key's default, filled in by the reader when the table leaves it out."""
    value = next(k.default for k in TABLES[name] if k.name == key)
    if value is REQUIRED:
        raise KeyError(f"{name}.{key} is required: it has no default")
    return value
