"""§5.3 and §5.4: run time against error over mesh and dt sweeps, generalized-α against TS
alpha2, the plastic model's cost against the elastic one."""
import argparse
import tempfile
from pathlib import Path

from ..harness import ROOT, warm_up
from ..registry import option, section
from ..sweeps import DYN_HEADER, integrator_variants, sweep

__all__ = ["dynamics"]


@section("dynamics", "§5.3 cantilever and §5.4 pendulum: run time against error over mesh and dt sweeps, "
         "generalized-α against TS alpha2, plastic against elastic cost",
         options=(option("--dynamics-t-ends", type=float, nargs=2, default=[0.05, 0.2],
                         help="dynamics: simulated seconds of the §5.3 and of the §5.4 runs"),
                  option("--dynamics-kinds", nargs="+", choices=["elastic", "plastic"], default=["elastic", "plastic"],
                         help="dynamics: the material models of the mesh and dt sweeps"),
                  option("--dynamics-scenes", nargs="+", choices=["cantilever", "pendulum"],
                         default=["cantilever", "pendulum"], help="dynamics: the scenes (§5.3, §5.4)")),
         tiny={"dynamics_t_ends": [0.0005, 0.0005], "dynamics_kinds": ["plastic"], "dynamics_scenes": ["cantilever"]})
def dynamics(args: argparse.Namespace) -> str:
    """§5.3 and §5.4: run time against error (mesh and dt sweeps against fine references),
    generalized-α against TS alpha2, and the plastic model's cost against the elastic one."""
    beam = {k: ROOT / "runs" / f"li2021_5_3_cantilever_{k}.toml" for k in ("elastic", "plastic")}
    plate = {k: ROOT / "runs" / f"li2021_5_4_pendulum_{k}.toml" for k in ("elastic", "plastic")}
    T_BEAM, T_PLATE = args.dynamics_t_ends
    lines = ["## Dynamics benchmark (`scripts/bench dynamics`)", ""]
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        # warm the Numba cache (in-plane, resultant and layered kernels) so that no row
        # counts JIT compilation
        for scene, sets in ((beam["plastic"], ["body.beam.divisions=[2,1]"]),
                            (beam["elastic"], ["body.beam.divisions=[2,1]"]),
                            (plate["elastic"], ["body.plate.divisions=[2,2]"]),
                            (plate["plastic"], ["body.plate.divisions=[2,2]"])):
            warm_up(scene, tmp / "warm", sets + ["analysis.t_end=0.0005"])
        if "cantilever" in args.dynamics_scenes:
            lines += [f"§5.3 plane-stress cantilever, 0-{T_BEAM} s, 2 ranks, error = max over time of |v_A - v_A,ref| / "
                      "max |v_A,ref|; meshes at dt = 1e-4 against 48x24, time steps on 12x6 against dt = 1.25e-5:", ""]
            lines += DYN_HEADER
            for kind in args.dynamics_kinds:
                t_end = [f"analysis.t_end={T_BEAM}"]
                lines += sweep(beam[kind], tmp, f"bm{kind}", [(f"{kind} {nu}x{nv}, dt 1e-4", [f"body.beam.divisions=[{nu},{nv}]"])
                                                              for nu, nv in ((6, 3), (12, 6), (24, 12), (48, 24))],
                                "vA", t_end)
                lines += sweep(beam[kind], tmp, f"bt{kind}", [(f"{kind} 12x6, dt {dt:g}", [f"analysis.dt={dt}"])
                                                              for dt in (4e-4, 2e-4, 1e-4, 1.25e-5)],
                                "vA", t_end + ["body.beam.divisions=[12,6]"])
            lines += ["", "Our generalized-α (Arnold-Brüls) against PETSc TSALPHA2 (`analysis.integrator = \"alpha2\"`), "
                      f"both ρ∞ = 0.8, §5.3 elastic 12x6, 0-{T_BEAM} s, 1 rank; error against our dt = 1.25e-5 run:", ""]
            lines += DYN_HEADER
            lines += sweep(beam["elastic"], tmp, "integ", integrator_variants((4e-4, 2e-4, 1e-4), 1.25e-5), "vA",
                            [f"analysis.t_end={T_BEAM}", "body.beam.divisions=[12,6]"], ranks=1)
        if "pendulum" in args.dynamics_scenes:
            lines += ["", f"§5.4 plate pendulum (clamped corner), 0-{T_PLATE} s, 2 ranks, error = max over time of "
                      "|u_z,tip - ref| / max |ref|; meshes at dt = 1e-4 against 16x16, time steps on 6x6 against "
                      "dt = 2.5e-5:", ""]
            lines += DYN_HEADER
            for kind in args.dynamics_kinds:
                t_end = [f"analysis.t_end={T_PLATE}"]
                lines += sweep(plate[kind], tmp, f"pm{kind}", [(f"{kind} {n}x{n}, dt 1e-4", [f"body.plate.divisions=[{n},{n}]"])
                                                               for n in (4, 6, 10, 16)], "tip_uz", t_end)
                lines += sweep(plate[kind], tmp, f"pt{kind}", [(f"{kind} 6x6, dt {dt:g}", [f"analysis.dt={dt}"])
                                                               for dt in (4e-4, 2e-4, 1e-4, 2.5e-5)],
                                "tip_uz", t_end + ["body.plate.divisions=[6,6]"])
    lines += ["", "The plastic model's cost is the ratio of the plastic to the elastic rows at equal mesh and dt "
              "(the elastic §5.4 scene uses closed-form resultants, the plastic one 5 layers)."]
    return "\n".join(lines) + "\n"
