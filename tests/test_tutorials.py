"""The tutorials' runnable files (docs/tutorials/) do what their pages say.

The snap-through tutorial walks through runs/sze_3_8_hinged_roof.toml, which
test_arclength_scenes.py::test_hinged_roof_follows_sze_through_both_limit_points runs against
ABAQUS S4R; the parameter-study tutorial is examples/thickness_sweep_5_1.py, run by
test_api.py::test_example_thickness_sweep."""
import numpy as np

from conftest import ROOT, read_history, run_cli

TUTORIALS = ROOT / "docs" / "tutorials"


def test_spin_up_keeps_the_angular_momentum_balance(tmp_path):
    """docs/tutorials/spin_up.toml: a blade clamped to a free rigid hub, spun up by a moment
    M(t) = 40 N m · ramp(0.5 s).  Nothing else acts about z, so the system's angular momentum
    about the origin equals the moment's impulse, L_z(t) = ∫M dt = M t²/(2T) before T and
    M (t - T/2) after: an exact balance the discrete solution meets to the integrator's error.
    Generalized-α (ρ∞ = 0.9, dt = 1e-3) is second order, not momentum conserving: measured
    1.2e-5 of the impulse at 1 s (growing with t); asserted 4e-5.  The clamp's equations hold
    to round-off (asserted 1e-10 of the blade's size), and the blade lags the hub (it bends):
    the hub turns faster than the rigid system would, ω > L_z / I_z."""
    run_cli(["run", TUTORIALS / "spin_up.toml", "--out", tmp_path, "--quiet"])
    h = read_history(tmp_path)
    t, L = h["time"], h["L_z"]
    M, T = 40.0, 0.5
    impulse = np.where(t < T, M * t * t / (2 * T), M * (t - T / 2))
    assert abs(t[-1] - 1.0) < 1e-12 and len(t) == 1000
    assert np.abs(L - impulse).max() <= 4e-5 * impulse[-1], np.abs(L - impulse).max() / impulse[-1]
    assert h["constraints"].max() < 1e-10 * 2.0
    # I_z of the rigid system: hub m a²/6, blade ρ h w [(x1³ - x0³)/3 + w² (x1 - x0)/12]
    hub = 20.0 * 0.4 ** 2 / 6
    blade = 2700.0 * 0.005 * 0.2 * ((2.2 ** 3 - 0.2 ** 3) / 3 + 0.2 ** 2 * 2.0 / 12)
    assert h["omega_hub"][-1] > L[-1] / (hub + blade)
