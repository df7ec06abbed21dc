"""Parametric surface patches with exact position and parameter derivatives.

Each patch maps (u, v) in a parameter rectangle to r(u, v) and gives r_u, r_v in
closed form, so the ANCF nodal slopes of a structured mesh are exact (docs/architecture.md).
Angles are given in degrees in scenes and used in radians as parameters.
"""
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..arrays import Array, FloatArray
from .errors import GeometryError
from .grid import GridSurface, read_point_grid

__all__ = ["Patch", "SURFACES", "SURFACE_DEFAULTS", "make_patch"]


@dataclass(frozen=True)
class Patch:
    kind: str
    u_range: tuple[float, float]
    v_range: tuple[float, float]
    params: dict

    def evaluate(self, u: Array | float, v: Array | float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """r, r_u, r_v at arrays u, v (same shape): three arrays (..., 3)."""
        return _EVALUATORS[self.kind](self.params, np.asarray(u, float), np.asarray(v, float))


def _rectangle(p, u, v):
    o = p["origin"]
    r = np.stack([o[0] + u, o[1] + v, o[2] + 0 * u], axis=-1)
    ru = np.broadcast_to(np.array([1.0, 0.0, 0.0]), r.shape).copy()
    rv = np.broadcast_to(np.array([0.0, 1.0, 0.0]), r.shape).copy()
    return r, ru, rv


# cylinder axes: (axis unit, radial direction at angle 0, direction the angle turns to)
_CYL_FRAMES = {
    "y": (np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])),
    "z": (np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])),
    "x": (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])),
}


def _cylinder(p, u, v):
    ax, d0, d1 = _CYL_FRAMES[p["axis"]]
    R = p["radius"]
    c, s = np.cos(u)[..., None], np.sin(u)[..., None]
    r = R * (c * d0 + s * d1) + v[..., None] * ax
    ru = R * (-s * d0 + c * d1)
    rv = np.broadcast_to(ax, r.shape).copy()
    return r, ru, rv


def _sphere(p, u, v):
    R = p["radius"]
    cu, su, cv, sv = np.cos(u), np.sin(u), np.cos(v), np.sin(v)
    r = R * np.stack([sv * cu, sv * su, cv], axis=-1)
    ru = R * np.stack([-sv * su, sv * cu, 0 * u], axis=-1)
    rv = R * np.stack([cv * cu, cv * su, -sv], axis=-1)
    return r, ru, rv


def _annulus(p, u, v):
    c, s = np.cos(v), np.sin(v)
    r = np.stack([u * c, u * s, 0 * u], axis=-1)
    ru = np.stack([c, s, 0 * u], axis=-1)
    rv = np.stack([-u * s, u * c, 0 * u], axis=-1)
    return r, ru, rv


def _grid(p, u, v):
    return p["surface"].evaluate(u, v)


_EVALUATORS = {"rectangle": _rectangle, "cylinder": _cylinder, "sphere": _sphere, "annulus": _annulus,
               "grid": _grid}
SURFACES = tuple(_EVALUATORS)


# the optional geometry keys' defaults of each surface (io/scene_keys.py documents them from here)
SURFACE_DEFAULTS: dict[str, dict[str, Any]] = {
    "rectangle": {"origin": [0.0, 0.0, 0.0]},
    "cylinder": {"axis": "y", "angles": [0.0, 90.0]},          # axial: [0, length]
    "sphere": {},
    "annulus": {"angles": [0.0, 360.0]},
    "grid": {},
}


def make_patch(body: Mapping[str, Any], where: str) -> "Patch":
    """Build a Patch from a validated [[body]] table; `where` names it in errors."""
    kind = body["surface"]
    if kind == "rectangle":
        Lx, Ly = body["lengths"]
        origin = tuple(body.get("origin", SURFACE_DEFAULTS["rectangle"]["origin"]))
        if Lx <= 0 or Ly <= 0:
            raise GeometryError(f"{where}.lengths: both lengths must be > 0, got {body['lengths']}")
        return Patch(kind, (0.0, Lx), (0.0, Ly), {"origin": origin})
    if kind == "cylinder":
        R = body["radius"]
        if R <= 0:
            raise GeometryError(f"{where}.radius must be > 0, got {R}")
        a0, a1 = np.radians(body.get("angles", SURFACE_DEFAULTS["cylinder"]["angles"]))
        s0, s1 = body.get("axial", [0.0, body["length"]])
        if not a1 > a0 or not s1 > s0:
            raise GeometryError(f"{where}: angles and axial ranges must increase")
        axis = body.get("axis", SURFACE_DEFAULTS["cylinder"]["axis"])
        return Patch(kind, (a0, a1), (s0, s1), {"radius": R, "axis": axis})
    if kind == "sphere":
        R = body["radius"]
        p0, p1 = np.radians(body["polar"])
        z0, z1 = np.radians(body["azimuth"])
        if R <= 0:
            raise GeometryError(f"{where}.radius must be > 0, got {R}")
        if not (0.0 < p0 < p1 < np.pi):
            raise GeometryError(f"{where}.polar = {body['polar']}: the patch must avoid the poles "
                                "(0 and 180 degrees), where r_u = 0 and no normal exists")
        if not z1 > z0:
            raise GeometryError(f"{where}.azimuth must increase")
        return Patch(kind, (z0, z1), (p0, p1), {"radius": R})
    if kind == "annulus":
        ri, ro = body["inner_radius"], body["outer_radius"]
        a0, a1 = np.radians(body.get("angles", SURFACE_DEFAULTS["annulus"]["angles"]))
        if not (0.0 < ri < ro):
            raise GeometryError(f"{where}: need 0 < inner_radius < outer_radius (got {ri}, {ro}); "
                                "at radius 0 the slope r_v vanishes")
        if not a1 > a0:
            raise GeometryError(f"{where}.angles must increase")
        return Patch(kind, (ri, ro), (a0, a1), {})
    if kind == "grid":
        P = read_point_grid(body["points"], body.get("grid_shape"), where)
        try:
            surface = GridSurface(P, periodic=body.get("periodic", ()))
        except ValueError as err:
            raise GeometryError(f"{where}.points: {err}") from None
        return Patch(kind, (0.0, surface.lengths[0]), (0.0, surface.lengths[1]), {"surface": surface})
    raise GeometryError(f"{where}.surface: unknown surface {kind!r}; one of {', '.join(SURFACES)}")
