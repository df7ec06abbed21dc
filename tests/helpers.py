"""Shared helpers for tests: serial element evaluation without PETSc."""
import numpy as np

from ancf_petsc.assembly.local import make_local_block
from ancf_petsc.io.scene import validate
from ancf_petsc.model import build_model

MAT = {"m": {"model": "elastic", "E": 1000.0, "nu": 0.3}}


def shell_scene(body, **extra):
    b = {"name": "s", "type": "shell", "thickness": 0.05, "material": "m", **body}
    raw = {"body": [b], "material": MAT, **extra}
    return validate(raw, "test")


def serial_block(scene):
    model = build_model(scene)
    block = model.blocks[0]
    lb = make_local_block(block, np.arange(len(block.dofs)), lambda g: g, model.X0)
    return model, lb


def assembled_force(lb, q, ndofs):
    lb.evaluate(q, tangent=False)
    F = np.zeros(ndofs)
    np.add.at(F, lb.ldofs.ravel(), lb.Fe.ravel())
    return F


def assembled_tangent(lb, q, ndofs):
    lb.evaluate(q, tangent=True)
    K = np.zeros((ndofs, ndofs))
    for e in range(lb.num_elements):
        K[np.ix_(lb.ldofs[e], lb.ldofs[e])] += lb.Ke[e]
    return K


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def rigidly_moved(X0, R, t):
    """Nodal coordinates after x -> R x + t: positions rotate and shift, slopes rotate."""
    X = X0.reshape(-1, 3, 3).copy()
    X = X @ R.T
    X[:, 0, :] += t
    return X.ravel()


def central_difference_jacobian(force, q, h):
    """Columns (force(q + h e_j) - force(q - h e_j)) / 2h."""
    K = np.empty((q.size, q.size))
    for j in range(q.size):
        dq = np.zeros(q.size)
        dq[j] = h
        K[:, j] = (force(q + dq) - force(q - dq)) / (2 * h)
    return K


def residual_differences(asm, x, load_factor, columns, h=1e-6):
    """Central differences of the assembled residual at x (a PETSc Vec, one rank) along the
    coordinates `columns`: the (ndofs, len(columns)) matrix the tangent's columns must match."""
    f = x.duplicate()
    out = np.empty((x.getSize(), len(columns)))
    for k, j in enumerate(columns):
        xp, xm = x.copy(), x.copy()
        xp.setValue(j, x.getValue(j) + h)
        xm.setValue(j, x.getValue(j) - h)
        asm.residual(xp, f, load_factor)
        fp = f.getArray().copy()
        asm.residual(xm, f, load_factor)
        out[:, k] = (fp - f.getArray()) / (2 * h)
    return out


def rectangle_toml(name, lengths, divisions, thickness, E, nu, density=None, body_extra=""):
    """The TOML of a flat rectangular shell body and its elastic material (named after the
    body): the start of the scenes the tests write as text."""
    rho = f"density = {density!r}\n" if density is not None else ""
    return (f'\n[[body]]\nname = "{name}"\ntype = "shell"\nsurface = "rectangle"\nlengths = {list(lengths)!r}\n'
            f'divisions = {list(divisions)!r}\nthickness = {thickness!r}\nmaterial = "{name}_material"\n{body_extra}'
            f'\n[material.{name}_material]\nmodel = "elastic"\nE = {E!r}\nnu = {nu!r}\n{rho}')


def elliptic_k(k):
    """The complete elliptic integral of the first kind K(k) = π / (2 AGM(1, √(1 − k²))), to
    round-off (the period of a pendulum from the amplitude 2 arcsin k is 4 √(l/g) K(k))."""
    import math
    a, b = 1.0, math.sqrt(1.0 - k * k)
    while abs(a - b) > 1e-15 * a:
        a, b = 0.5 * (a + b), math.sqrt(a * b)
    return math.pi / (2 * a)
