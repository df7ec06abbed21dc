"""The error of geometry and meshing (its own module: patches.py and grid.py both raise it,
and patches.py builds grid surfaces, so neither may import the other for it)."""

__all__ = ["GeometryError"]


class GeometryError(ValueError):
    """A mesh that cannot be built; the message names the body and the cause."""
