"""Probe values for history.csv (SCENES.md [[probe]]), reduced over the ranks."""
import numpy as np

COMPONENT = {"x": 0, "y": 1, "z": 2}


class Probes:
    def __init__(self, scene, model, assembler):
        self.asm = assembler
        self.mpi = assembler.comm.tompi4py()
        self.items = []
        for p in scene["probe"]:
            q = p["quantity"]
            rows = None
            if p["name"] in model.node_sets:
                rows = assembler.owned_nodes_of(model.node_sets[p["name"]])
                count = len(model.node_sets[p["name"]])
            else:
                count = 1
            bodies = {sel.split(":", 1)[0] for sel in p["at"]}
            self.items.append((p["name"], q, rows, count, bodies))

    @property
    def names(self):
        return [name for name, *_ in self.items]

    def values(self, x, load_factor, dynamics=None):
        xa = x.getArray(readonly=True)
        x0 = self.asm.X0.getArray(readonly=True)
        ra = self.asm.reaction.getArray(readonly=True)
        local = np.zeros(len(self.items))
        global_only = {}
        for k, (name, q, rows, count, bodies) in enumerate(self.items):
            if q == "load_factor":
                global_only[k] = load_factor
            elif q == "energy_strain":
                global_only[k] = self.asm.strain_energy(x)
            elif q == "eps_p_max":
                global_only[k] = self.asm.max_plastic_strain(bodies)
            elif q == "energy_kinetic":
                global_only[k] = dynamics.kinetic_energy()
            else:
                kind, comp = q.split(".")
                idx = rows + COMPONENT[comp]
                if kind == "u":
                    local[k] = (xa[idx] - x0[idx]).sum() / count       # mean over the set
                elif kind == "r":
                    local[k] = xa[idx].sum() / count
                elif kind == "reaction":
                    local[k] = ra[idx].sum()                           # total over the set
                elif kind == "v":
                    local[k] = dynamics.v.getArray(readonly=True)[idx].sum() / count
        total = np.array(self.mpi.allreduce(local))
        for k, v in global_only.items():
            total[k] = v
        return total
