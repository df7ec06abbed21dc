"""PETSc's own arc-length solver (SNESNEWTONAL) as an alternative driver (filled in below)."""


def run_newtonal(analysis, problem, on_step, log=print):
    raise NotImplementedError
