"""The joint equations on a rank: its share of Φ(q), Φ_qᵀλ and the COO entries of Φ_q.

Each rank holds the triplets whose coordinate it owns; Φ is completed by one allreduce
(the number of equations is small: a few per joint).  The multipliers λ are kept
replicated on every rank; in the saddle-point matrix they are the last m unknowns,
owned by the last rank.
"""
import numpy as np


class DistributedJoints:
    def __init__(self, equations, owned, comm):
        self.mpi = comm.tompi4py()
        self.count = equations.count
        lo, hi = owned
        mine = (equations.coordinate >= lo) & (equations.coordinate < hi)
        self.equation = equations.equation[mine]
        self.coordinate = equations.coordinate[mine]           # global
        self.local = self.coordinate - lo                      # into the owned array
        self.coefficient = equations.coefficient[mine]
        self._target_share = np.zeros(self.count)
        # each equation's target is subtracted once, by the rank holding its first triplet
        first = {}
        for e, c in zip(equations.equation, equations.coordinate):
            first.setdefault(int(e), int(c))
        for e, c in first.items():
            if lo <= c < hi:
                self._target_share[e] = equations.target[e]

    def residual(self, x_owned):
        """Φ(q) (m,), the same on every rank."""
        phi = -self._target_share.copy()
        np.add.at(phi, self.equation, self.coefficient * x_owned[self.local])
        return np.array(self.mpi.allreduce(phi)) if self.mpi.Get_size() > 1 else phi

    def add_force(self, f_owned, lam, factor=1.0):
        """f += factor Φ_qᵀ λ on the owned rows."""
        np.add.at(f_owned, self.local, factor * self.coefficient * lam[self.equation])

    def coo_entries(self, first_multiplier):
        """(rows, cols) of Φ_q (rows first_multiplier + equation) then of Φ_qᵀ."""
        lam = first_multiplier + self.equation
        return np.concatenate([lam, self.coordinate]), np.concatenate([self.coordinate, lam])

    def coo_values(self, scale):
        return np.concatenate([scale * self.coefficient, scale * self.coefficient])
