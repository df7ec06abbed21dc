"""The rigid-body motions of a model in its coordinates: the near null space that algebraic
multigrid (PETSc's GAMG, smoothed aggregation) needs to build coarse spaces for elasticity,
and the motions a static model's supports may leave free (mechanism.py).

ANCF coordinates move under a rigid motion as the positions and directions they are: a
translation t adds t to every position r (a shell node's r, a rigid body's centre) and leaves the
slopes r_u, r_v and the body axes e_k alone; an infinitesimal rotation ω about a centre c adds
ω × (r − c) to a position and ω × g to every direction g (r_u ↦ R r_u):

    δr = t + ω × (r − c),  δr_u = ω × r_u,  δr_v = ω × r_v.
"""
from typing import Any

import numpy as np

from ..arrays import FloatArray

__all__ = ["MOTIONS", "motion_of_vectors", "rigid_body_modes"]

MOTIONS = ("translation along x", "translation along y", "translation along z",
           "rotation about x", "rotation about y", "rotation about z")


def motion_of_vectors(vectors: FloatArray, k: int, centre: FloatArray) -> FloatArray:
    """Motion k of MOTIONS (0-2 translations, 3-5 rotations about `centre`) of (n, g, 3)
    vectors whose first of the g is a position and the others directions."""
    out = np.zeros_like(vectors)
    if k < 3:
        out[:, 0, k] = 1.0
        return out
    axis = np.eye(3)[k - 3]
    out[:] = np.cross(axis, vectors)
    out[:, 0] = np.cross(axis, vectors[:, 0] - centre)
    return out


def rigid_body_modes(model: Any) -> FloatArray:
    """(6, ndofs): the motions of MOTIONS about the origin of every shell node and rigid body
    at the reference coordinates X0; zero on the held coordinates."""
    X0 = np.asarray(model.X0, float)
    modes = np.zeros((6, X0.size))
    origin = np.zeros(3)
    node_dof = np.asarray(model.node_dof)                   # (nodes, 9), -1: an absent slot
    groups = [node_dof] + [np.asarray(rb.dofs, np.int64).reshape(1, 12) for rb in model.rigid_bodies]
    for dofs in groups:
        present = dofs >= 0
        vectors = np.where(present, X0[np.maximum(dofs, 0)], 0.0).reshape(len(dofs), -1, 3)
        for k in range(6):
            modes[k, dofs[present]] = motion_of_vectors(vectors, k, origin).reshape(len(dofs), -1)[present]
    modes[:, np.asarray(model.constrained, np.int64)] = 0.0
    return modes
