"""The constraint equations on a rank: its share of Φ(q), Φ_qᵀλ and the COO entries of Φ_q.

Linear joint equations (joints.py) come as triplets; each rank holds those whose
coordinate it owns, and Φ is completed by one allreduce (a few equations per joint).
After them come the six normality/orthogonality equations of each rigid body
(rigid.py), then the quadratic equations of the bodies' joints (joints.py: ½zᵀQz + bᵀz + c),
all evaluated by the last rank, which owns the bodies' natural coordinates; their
Jacobian changes with q and their Hessian Σλ∂²Φ enters the structural block (the quadratic
ones' cross blocks between two bodies on the pattern's pair slots).  The
multipliers λ are replicated on every rank; in the saddle-point matrix they are the last
m unknowns, owned by the last rank.
"""
from typing import Any, Optional, Sequence, Union

import numpy as np

from . import rigid

__all__ = ["DistributedJoints"]


class DistributedJoints:
    def __init__(self, equations: Any, owned: tuple[int, int], comm: Any, rigid_local: Optional[np.ndarray] = None,
                 held_local: Union[np.ndarray, Sequence[int]] = ()) -> None:
        self.mpi = comm.tompi4py()
        lo, hi = owned
        self._lo = lo
        self.linear_count = equations.count
        rigid_all = np.zeros((0, 12), np.int64) if rigid_local is None else rigid_local
        # a rigid body held in place ([[fix]] at = ["BODY"]) satisfies its six equations
        # identically: they are left out (their multipliers would be undetermined)
        held = np.zeros(hi - lo, bool)
        held[np.asarray(held_local, np.int64)] = True
        self._rigid_active = ~held[rigid_all].any(axis=1) if len(rigid_all) else np.zeros(0, bool)
        self._n_rigid_all = len(rigid_all)
        self.rigid_local = rigid_all[self._rigid_active]
        self.nb = self.mpi.allreduce(len(self.rigid_local))
        self.quadratic_count = equations.quadratic_count
        self.count = self.linear_count + rigid.EQUATIONS_PER_BODY * self.nb + self.quadratic_count
        # the quadratic equations: on the rank of the rigid bodies (their coordinates, local)
        here = len(rigid_all) > 0 and self.quadratic_count > 0
        bodies = equations.quad_bodies
        self._quad_local = (np.concatenate([rigid_all[bodies[:, 0]], rigid_all[bodies[:, 1]]], axis=1) if here
                            else np.zeros((0, 24), np.int64))
        self._quad_Q, self._quad_b, self._quad_c = equations.quad_Q, equations.quad_b, equations.quad_c
        self._quad_bodies = bodies
        self._quad_eq = self.linear_count + rigid.EQUATIONS_PER_BODY * self.nb + np.arange(self.quadratic_count)
        self.pairs = equations.body_pairs() if here else []
        mine = (equations.coordinate >= lo) & (equations.coordinate < hi)
        self.equation = equations.equation[mine]
        self.coordinate = equations.coordinate[mine]           # global
        self.local = self.coordinate - lo                      # into the owned array
        self.coefficient = equations.coefficient[mine]
        self._target_share = np.zeros(self.count)
        # each equation's target is subtracted once, by the rank holding its first triplet
        first: dict[int, int] = {}
        for e, c in zip(equations.equation, equations.coordinate):
            first.setdefault(int(e), int(c))
        for e, c in first.items():
            if lo <= c < hi:
                self._target_share[e] = equations.target[e]
        # held coordinates' rows are the identity (assembler.py): the constraint forces
        # Φ_qᵀλ must not enter them (a joint to a held rigid body touches such coordinates)
        self._free_row = ~held
        # rigid bodies (all on the last rank, or none here): equation rows and e-columns
        nb_here = len(self.rigid_local)
        self._rigid_eq = (self.linear_count + np.arange(rigid.EQUATIONS_PER_BODY * nb_here)
                          ).reshape(nb_here, rigid.EQUATIONS_PER_BODY)
        self._rigid_e = self.rigid_local[:, 3:] + lo                 # (nb, 9) global
        # the linear equations' forces on free rows (add_force: at every Newton iteration)
        free = self._free_row[self.local]
        self._lin_rows, self._lin_equation = self.local[free], self.equation[free]
        self._lin_coefficient = self.coefficient[free]

    def residual_share(self, x_owned: np.ndarray) -> np.ndarray:
        """This rank's share of Φ(q) (m,): the ranks' shares sum to Φ (a solver that
        reduces several quantities at once adds it to its own reduction)."""
        phi = -self._target_share.copy()
        np.add.at(phi, self.equation, self.coefficient * x_owned[self.local])
        if len(self.rigid_local):
            phi[self._rigid_eq.ravel()] += rigid.residual(x_owned[self.rigid_local]).ravel()
        if len(self._quad_local):
            z = x_owned[self._quad_local]
            phi[self._quad_eq] += (0.5 * np.einsum("ei,eij,ej->e", z, self._quad_Q, z)
                                   + np.einsum("ei,ei->e", self._quad_b, z) + self._quad_c)
        return phi

    def _quadratic_gradient(self, x_owned: np.ndarray) -> np.ndarray:
        """Qz + b of each quadratic equation (nq, 24)."""
        z = x_owned[self._quad_local]
        return np.einsum("eij,ej->ei", self._quad_Q, z) + self._quad_b

    def residual(self, x_owned: np.ndarray) -> np.ndarray:
        """Φ(q) (m,), the same on every rank."""
        phi = self.residual_share(x_owned)
        if self.mpi.Get_size() > 1:
            self.mpi.Allreduce(phi.copy(), phi)
        return phi

    def velocity_term(self, x_owned: np.ndarray, v_owned: np.ndarray) -> np.ndarray:
        """(Φ_q q̇)_q q̇ (m,): zero for the linear joints, the rigid bodies' from rigid.py."""
        out = np.zeros(self.count)
        if len(self.rigid_local):
            out[self._rigid_eq.ravel()] = rigid.velocity_term(v_owned[self.rigid_local]).ravel()
        if len(self._quad_local):
            zd = v_owned[self._quad_local]
            out[self._quad_eq] = np.einsum("ei,eij,ej->e", zd, self._quad_Q, zd)
        return np.array(self.mpi.allreduce(out)) if self.mpi.Get_size() > 1 else out

    def add_force(self, f_owned: np.ndarray, lam: np.ndarray, factor: float = 1.0,
                  x_owned: Optional[np.ndarray] = None) -> None:
        """f += factor Φ_qᵀ λ on the owned rows (x_owned: the state, for rigid bodies)."""
        np.add.at(f_owned, self._lin_rows, factor * self._lin_coefficient * lam[self._lin_equation])
        if len(self.rigid_local):
            assert x_owned is not None, "rigid bodies' constraint forces depend on the state"
            rigid.add_constraint_force(f_owned, x_owned, self.rigid_local, self._rigid_eq, lam, factor,
                                       self._free_row)
        if len(self._quad_local):
            assert x_owned is not None
            g = factor * lam[self._quad_eq][:, None] * self._quadratic_gradient(x_owned)
            free = self._free_row[self._quad_local]
            np.add.at(f_owned, self._quad_local[free], g[free])

    def coo_entries(self, first_multiplier: int) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of Φ_q (rows first_multiplier + equation) then of Φ_qᵀ."""
        lam = first_multiplier + self.equation
        rows, cols = [lam], [self.coordinate]
        if len(self.rigid_local):
            r = np.repeat(first_multiplier + self._rigid_eq, 9, axis=1).ravel()     # (nb*6*9,)
            c = np.tile(self._rigid_e, (1, rigid.EQUATIONS_PER_BODY)).ravel()
            rows.append(r)
            cols.append(c)
        if len(self._quad_local):
            rows.append(np.repeat(first_multiplier + self._quad_eq, 24))
            cols.append((self._quad_local + self._lo).ravel())
        r_all, c_all = np.concatenate(rows), np.concatenate(cols)
        return np.concatenate([r_all, c_all]), np.concatenate([c_all, r_all])

    def coo_values(self, scale: Union[float, np.ndarray], x_owned: Optional[np.ndarray] = None) -> np.ndarray:
        """Φ_q entries, then the Φ_qᵀ ones (zero in held coordinates' rows)."""
        v = [scale * self.coefficient]
        free = [self._free_row[self.local]]
        if len(self.rigid_local):
            assert x_owned is not None          # (rigid bodies' Jacobians depend on the state)
            v.append(scale * rigid.jacobian(x_owned[self.rigid_local]).ravel())
            free.append(np.tile(self._free_row[self.rigid_local[:, 3:]], (1, rigid.EQUATIONS_PER_BODY)).ravel())
        if len(self._quad_local):
            assert x_owned is not None
            v.append(scale * self._quadratic_gradient(x_owned).ravel())
            free.append(self._free_row[self._quad_local].ravel())
        values = np.concatenate(v)
        return np.concatenate([values, values * np.concatenate(free)])

    def hessian_values(self, lam: np.ndarray) -> np.ndarray:
        """Σ λ ∂²Φ of the rigid bodies, (nb, 12, 12) (zero in the r rows/columns)."""
        H = np.zeros((self._n_rigid_all, 12, 12))
        if len(self.rigid_local):
            H[self._rigid_active, 3:, 3:] = rigid.hessian(lam[self._rigid_eq])
        if len(self._quad_local):
            HQ = lam[self._quad_eq][:, None, None] * self._quad_Q            # (nq, 24, 24)
            for (a, b), h in zip(self._quad_bodies, HQ):                     # joints: a handful
                H[a] += h[:12, :12]
                H[b] += h[12:, 12:]
                if a == b:                                                   # to the ground: z_to repeats z
                    H[a] += h[:12, 12:] + h[12:, :12]
        return H

    def pair_hessian_values(self, lam: np.ndarray) -> np.ndarray:
        """The quadratic equations' Σ λ ∂²Φ blocks between two bodies, (npairs, 2, 12, 12):
        rows of the first, columns of the second, then the transpose (self.pairs' order, the
        layout's rigid_pairs)."""
        H = np.zeros((len(self.pairs), 2, 12, 12))
        if len(self._quad_local):
            where = {pair: i for i, pair in enumerate(self.pairs)}
            for (a, b), lam_e, Q in zip(self._quad_bodies, lam[self._quad_eq], self._quad_Q):
                if a == b:
                    continue
                i = where[(min(a, b), max(a, b))]
                ab, ba = lam_e * Q[:12, 12:], lam_e * Q[12:, :12]
                H[i, 0] += ab if a < b else ba
                H[i, 1] += ba if a < b else ab
        return H
