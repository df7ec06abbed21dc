"""Names for the array types in the kernels' and the model's signatures.

Annotations only: Numba compiles for the arrays it is given and NumPy checks nothing.  The
dtype each name stands for (float64, int64, bool) is the convention of every caller; it is
not spelt into the type (NDArray[Any]) because NumPy's stubs lose dtypes through ordinary
arithmetic (a float64 array times a Python float types as floating[Any] | complexfloating),
so a precise dtype would make the type checker flag correct code."""
from typing import Any

from numpy.typing import NDArray

__all__ = ["Array", "BoolArray", "FloatArray", "IntArray"]

FloatArray = NDArray[Any]      # float64: coordinates, forces, element matrices, layer histories
IntArray = NDArray[Any]        # int64: degree-of-freedom maps, node numbers, element lists
BoolArray = NDArray[Any]       # bool: masks
Array = NDArray[Any]           # any array a caller passes (converted inside)
