"""Bounds every input value obeys (io/scene.py validates them; geometry/grid.py holds a
points file to the same).

MAX_MAGNITUDE: the largest magnitude of a real input.  The element arithmetic multiplies
moduli, lengths cubed and their squares (E h³/L² ... in the tangent), and a value beyond
this makes those products overflow double precision; no unit system needs more (steel
in Pa: 2e11).
"""

__all__ = ["MAX_MAGNITUDE"]

MAX_MAGNITUDE = 1e15
