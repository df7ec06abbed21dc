"""Joint equations Φ(q) = 0 of a model (SCENES.md [[joint]]), free of PETSc.

Joints to the ground are linear in the absolute nodal coordinates, Φ(q) = G q - g with
a constant G: a `spherical` joint ties a node's position r to its reference point (three
equations per node), a `clamp` ties r, r_u and r_v (nine).  G is stored as triplets
(equation, coordinate, coefficient) so that the distributed operator (distributed.py)
and the constant constraint Jacobian of the index-3 DAE (Li et al. Eq. 90) come from
the same data.  In dynamics the equations enter with Lagrange multipliers λ, the
generalised constraint force being -Φ_qᵀλ; statics eliminates them as held coordinates.
"""
from dataclasses import dataclass, field

import numpy as np

from ..geometry.mesh import DOFS_PER_NODE

JOINT_COORDS = {"spherical": (0, 1, 2), "clamp": tuple(range(DOFS_PER_NODE))}


@dataclass
class JointEquations:
    equation: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))   # (nnz,)
    coordinate: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (nnz,)
    coefficient: np.ndarray = field(default_factory=lambda: np.zeros(0))          # (nnz,)
    target: np.ndarray = field(default_factory=lambda: np.zeros(0))               # (m,) g
    labels: list = field(default_factory=list)        # (joint index, type) per joint, for messages

    @property
    def count(self):
        return self.target.size

    def residual(self, q):
        """Φ(q) = G q - g on a full coordinate array (tests and serial checks)."""
        phi = -self.target.copy()
        np.add.at(phi, self.equation, self.coefficient * q[self.coordinate])
        return phi

    def held_coordinates(self):
        """The coordinates a ground joint holds (statics eliminates them)."""
        return np.unique(self.coordinate)


def ground_joint_equations(joints, X0, node_dof):
    """joints: [(type, nodes)] with `to = ground`; returns JointEquations with G rows of the
    identity on the held coordinates and g their reference values (a node of an in-plane
    body has no z slots: its spherical joint holds r.x and r.y)."""
    coords = []
    out = JointEquations()
    for k, (jtype, nodes) in enumerate(joints):
        c = node_dof[nodes][:, list(JOINT_COORDS[jtype])].ravel()
        coords.append(c[c >= 0])
        out.labels.append((k, jtype))
    if not coords:
        return out
    c = np.concatenate(coords).astype(np.int64)
    out.equation = np.arange(c.size, dtype=np.int64)
    out.coordinate = c
    out.coefficient = np.ones(c.size)
    out.target = X0[c].copy()
    return out
