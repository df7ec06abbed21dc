"""The rigid-body motions as a matrix's near null space: what algebraic multigrid (-pc_type
gamg, smoothed aggregation) needs to build its coarse spaces for elasticity (PETSc's manual,
PCGAMG: "MatSetNearNullSpace ... the rigid body modes"; the motions: assembly/rigid_modes.py)."""
from typing import Any

from petsc4py import PETSc

__all__ = ["MULTIGRID_PCS", "rigid_motion_space"]

# the preconditioners that read a near null space
MULTIGRID_PCS = ("gamg", "ml", "hypre")


def rigid_motion_space(asm: Any, A: PETSc.Mat) -> PETSc.NullSpace:
    """The assembler's rigid motions (asm.rigid_motions(): (6, owned)) as Vecs of A,
    orthonormalised (MatNullSpace requires it), those the model cannot make (an in-plane
    body's z) dropped."""
    vecs: list[PETSc.Vec] = []
    for mode in asm.rigid_motions():
        v = A.createVecRight()
        v.setArray(mode)
        for w in vecs:
            v.axpy(-v.dot(w), w)
        norm = float(v.norm())  # type: ignore[arg-type]  # (NORM_2: a float)
        if norm > 1e-8:
            v.scale(1.0 / norm)
            vecs.append(v)
    return PETSc.NullSpace().create(vectors=vecs, comm=A.getComm())
