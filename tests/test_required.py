"""The required value of a parameter (``analyses.required``): the smallest blade damping n_b that
keeps the rotor stable at every speed of a range, checked against a brute-force eigenvalue scan
in numpy, a loop of single rotors, the damper sizing (``gr-jax size``) and a sweep file.

Every search here shares one scan (n_b in [0.12, 20], 33 log-spaced values) and one speed range
(0.3 to 4 Hz, 38 speeds), so the search is compiled once batched and once for a single rotor.
The rotors: the Tang & Dowell preset at fuselage damping n_x = 0 (no n_b suffices), 0.15 (a
stable window of n_b that closes again near 9: too much blade damping destabilises the body
mode), 1.0 (stable already at n_b = 0.12) and, for the sizing, 0.2.
"""

from __future__ import annotations

import h5py
import jax
import numpy as np
import pytest

from sweep_files import write_yaml
from gr_jax import cli
from gr_jax.analyses.required import required_value
from gr_jax.analyses.worst_case import worst_growth_rate
from gr_jax.batching import batch_rotor
from gr_jax.models.multiblade import coupled_matrices, reactionless_eigenvalues
from gr_jax.parameters import tang_dowell_1986
from gr_jax.results import REQUIRED

SPEEDS = np.linspace(0.3, 4.0, 38)
LOWER, UPPER = 0.12, 20.0
N_X = np.array([0.0, 0.15, 1.0])
BASE = tang_dowell_1986()


@pytest.fixture(scope="module")
def batch():
    """The required n_b of the three rotors, one batched call."""
    rotors = batch_rotor(BASE, n_x=N_X)
    return jax.tree_util.tree_map(np.asarray, required_value(rotors, "n_b", LOWER, UPPER, SPEEDS))


def brute_growth_rate(params, n_b, Omega) -> np.ndarray:
    """The largest real part [Hz] over every (n_b, Omega) pair of the outer product, from numpy's
    eigenvalues of the first-order state matrix built in numpy from the model's M, C, K, and the
    reactionless blades' own eigenvalues: no scan, no golden section, no Coleman speeds."""
    nb, om = (a.ravel() for a in np.meshgrid(np.asarray(n_b, float), np.asarray(Omega, float), indexing="ij"))
    rotors = batch_rotor(params, n_b=nb)
    M, C, K = (np.asarray(m) for m in jax.vmap(coupled_matrices)(rotors, om))
    n = M.shape[-1]
    A = np.zeros((nb.size, 2 * n, 2 * n))
    A[:, :n, n:] = np.eye(n)
    A[:, n:, :n] = -np.linalg.solve(M, K)
    A[:, n:, n:] = -np.linalg.solve(M, C)
    coupled = np.max(np.linalg.eigvals(A).real, axis=-1)
    blades = np.max(np.asarray(jax.vmap(reactionless_eigenvalues)(rotors, om)).real, axis=-1)
    return np.maximum(coupled, blades).reshape(np.size(n_b), np.size(Omega))


def test_the_statuses_of_the_three_rotors(batch):
    assert batch.status.tolist() == [REQUIRED.none, REQUIRED.found, REQUIRED.stable_at_lower]
    assert np.isnan(batch.value[0]) and np.isnan(batch.critical_Omega[0]) and batch.stable_intervals[0] == 0
    assert batch.value[2] == LOWER and batch.stable_intervals[2] == 1 and np.isnan(batch.upper_edge[2])
    # At the required value the worst growth rate touches zero from below: within the bisection's
    # 1e-6 relative step in n_b times the slope (~0.1 Hz per unit n_b here), ~1e-7 Hz.
    assert -1e-6 < batch.growth_rate[1] <= 0.0


def test_no_blade_damping_suffices_without_fuselage_damping(batch):
    """n_x = 0: at every n_b of a dense log grid the brute-force scan finds an unstable speed."""
    n_b = np.geomspace(LOWER, UPPER, 120)
    rates = brute_growth_rate(BASE.replace(n_x=0.0), n_b, np.linspace(0.3, 4.0, 400))
    assert np.all(rates.max(axis=1) > 0)


def test_the_required_value_and_the_upper_edge_against_a_brute_force_scan(batch):
    """n_x = 0.15: the stable set is an interval [required, upper edge] inside [0.12, 20], not one
    ending at 20. Just below the required value (and just above the upper edge) numpy's
    eigenvalues find an unstable speed near the critical one; just inside, none at a dense scan of
    the whole range. A relative offset of 1e-4 is 100 times the bisection's tolerance; the
    unstable band there is narrow, so it is looked for on a fine grid (1e-5 Hz) around the
    critical speed (any unstable speed is a witness, wherever it was looked for)."""
    rotor = BASE.replace(n_x=0.15)
    value, edge, critical = batch.value[1], batch.upper_edge[1], batch.critical_Omega[1]
    assert batch.stable_intervals[1] == 1
    assert LOWER < value < edge < UPPER
    near = critical + np.linspace(-0.01, 0.01, 2001)
    whole = np.linspace(0.3, 4.0, 3701)
    assert brute_growth_rate(rotor, [value * (1 - 1e-4)], near).max() > 0
    assert brute_growth_rate(rotor, [value * (1 + 1e-4), edge * (1 - 1e-4)], whole).max() <= 0
    above = worst_growth_rate(rotor.replace(n_b=edge * (1 + 1e-4)), SPEEDS)
    assert brute_growth_rate(rotor, [edge * (1 + 1e-4)], float(above.Omega) + np.linspace(-0.01, 0.01, 2001)).max() > 0
    # and the whole stable set on a coarse grid: one interval, between the two edges.
    n_b = np.geomspace(LOWER, UPPER, 81)
    stable = brute_growth_rate(rotor, n_b, whole).max(axis=1) <= 0
    inside = (n_b >= value) & (n_b <= edge)
    assert np.array_equal(stable, inside)


def test_a_loop_of_single_rotors_gives_the_batch(batch):
    for i, n_x in enumerate(N_X):
        one = required_value(BASE.replace(n_x=float(n_x)), "n_b", LOWER, UPPER, SPEEDS)
        assert int(one.status) == batch.status[i]
        for name in ("value", "critical_Omega", "upper_edge", "growth_rate"):
            # The same arithmetic batched or not, up to the ordering of floating-point sums.
            np.testing.assert_allclose(float(getattr(one, name)), getattr(batch, name)[i], rtol=1e-9, atol=1e-12,
                                       equal_nan=True)


def test_the_required_value_is_the_sizing_optimum(tmp_path):
    """``gr-jax size`` minimising n_b subject to peak_growth_rate <= 0 at the same 38 speeds solves
    the same problem with a smooth maximum over the speeds alone. Its exact peak at the optimum is
    in [-gap, 0] (gap: the sizing's gap_tol_hz, 1e-4 Hz, once the smoothing is closed), while the
    required value's peak is refined between the speeds (D: how much higher the refined peak is
    at the sizing optimum, measured). With the slope s = dF/dn_b < 0 at the required value, the
    sizing optimum lies in [required - D / |s|, required + gap / |s|]; 1.5 times that for the
    curvature of F over the interval and 1e-6 relative for the two solvers' tolerances."""
    from gr_jax.sizing.config import parse_sizing
    from gr_jax.sizing.driver import run_sizing

    text = (f"model: {{preset: tang_dowell_1986, params: {{n_x: 0.2}}}}\n"
            f"design: {{n_b: {{init: 0.5, lower: {LOWER}, upper: 2.0}}}}\n"
            "speeds: {start: 0.3, stop: 4.0, num: 38}\n"
            "objective: {minimize: size}\n"
            "constraints: {peak_growth_rate: {max: 0.0}}\n"
            "check: {time_integration: false, speeds: 3, grid: 0}\n"
            f"output: {tmp_path / 'size.h5'}\n")
    spec = parse_sizing(text)
    np.testing.assert_array_equal(spec.speeds, SPEEDS)
    report = run_sizing(spec, progress=None)
    assert report.result.converged
    sized = float(report.result.design["n_b"])
    exact = float(report.result.quantities["peak_growth_rate_exact"])
    gap = spec.sharpness.gap_tol_hz
    assert -gap - 1e-9 <= exact <= 1e-9
    rotor = BASE.replace(n_x=0.2)
    found = required_value(rotor, "n_b", LOWER, UPPER, SPEEDS)
    value = float(found.value)
    h = 1e-3 * value
    slope = float(worst_growth_rate(rotor.replace(n_b=value + h), SPEEDS).growth_rate
                  - worst_growth_rate(rotor.replace(n_b=value - h), SPEEDS).growth_rate) / (2 * h)
    assert slope < 0
    refined_excess = float(worst_growth_rate(rotor.replace(n_b=sized), SPEEDS).growth_rate) - exact
    assert refined_excess >= -1e-12
    low = value - 1.5 * refined_excess / abs(slope) - 1e-6 * value
    high = value + 1.5 * gap / abs(slope) + 1e-6 * value
    assert low <= sized <= high


def test_a_sweep_writes_required_and_resumes(tmp_path, batch, capsys):
    config = {
        "model": {"preset": "tang_dowell_1986"},
        "grid": {"Omega": SPEEDS.tolist(), "n_x": N_X.tolist()},
        "analyses": {"required": {"parameter": "n_b", "lower": LOWER, "upper": UPPER}},
        "output": str(tmp_path / "req.h5"),
        "plots": [{"kind": "required", "x": "n_x"}],
    }
    path = write_yaml(tmp_path / "req.yaml", config)
    assert cli.main(["run", path]) == 0
    with h5py.File(tmp_path / "req.h5") as f:
        group = f["required"]
        np.testing.assert_array_equal(group["n_b"][()], batch.value)
        np.testing.assert_array_equal(group["status"][()], batch.status)
        np.testing.assert_array_equal(group["upper_edge"][()], batch.upper_edge)
        np.testing.assert_array_equal(group["critical_Omega"][()], batch.critical_Omega)
        assert group["n_b"].attrs["units"] == "Hz" and group["critical_Omega"].attrs["units"] == "Hz"
        assert group["status"].attrs["flag_meanings"] == REQUIRED.flag_meanings
        assert group.attrs["parameter"] == "n_b" and group.attrs["lower"] == LOWER and group.attrs["upper"] == UPPER
        assert f["progress/stage_required"][()].all()
    assert (tmp_path / "req_plots" / "req_required.png").exists()
    # A run killed after the grid: the stage's mask says nothing is done; the rerun computes it.
    with h5py.File(tmp_path / "req.h5", "r+") as f:
        f["progress/stage_required"][...] = 0
        f["required/n_b"][...] = np.nan
        f["progress/post_done"][0] = 0
    capsys.readouterr()
    assert cli.main(["run", path]) == 0
    with h5py.File(tmp_path / "req.h5") as f:
        np.testing.assert_array_equal(f["required/n_b"][()], batch.value)


@pytest.mark.parametrize("required, message", [
    ({"parameter": "sigma", "lower": 0.1, "upper": 1.0}, "analyses.required.parameter: sigma does not enter the linear"),
    ({"parameter": "n_z", "lower": 0.1, "upper": 1.0}, "analyses.required.parameter:"),
    ({"parameter": "n_b", "lower": 1.0, "upper": 0.5}, "analyses.required.upper: must be above lower (1.0), got 0.5"),
    ({"parameter": "n_x", "lower": 0.1, "upper": 1.0}, "analyses.required.parameter: n_x is also a grid axis"),
    ({"parameter": "n_b", "lower": 0.1, "upper": 1.0, "limits": True}, "analyses.required.limits: true needs the sweep's limits"),
    ({"parameter": "n_b", "lower": 0.1, "upper": 1.0, "limits": "yes"}, "analyses.required.limits: must be true or false"),
])
def test_bad_input_names_the_key_and_writes_nothing(tmp_path, capsys, required, message):
    config = {
        "model": {"preset": "tang_dowell_1986"},
        "grid": {"Omega": [1.0, 2.0], "n_x": [0.1, 0.2]},
        "analyses": {"required": required},
        "output": str(tmp_path / "bad.h5"),
    }
    path = write_yaml(tmp_path / "bad.yaml", config)
    assert cli.main(["run", path]) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert not (tmp_path / "bad.h5").exists()


def test_a_stable_window_between_the_scan_values_is_found():
    """n_x = 0.13: n_b is stable only from ~0.41 to ~1.03. A 3-value linear scan of [0.2, 2]
    (0.2, 1.1, 2.0) sees no stable value; its middle value is a positive local minimum, whose
    golden section (between 0.2 and 2.0) lands in the window, and the bisections then find the
    edges that the 33-value log scan of [0.12, 20] finds (each to its 1e-6 relative tolerance;
    1e-5 allows for both)."""
    rotor = BASE.replace(n_x=0.13)
    fine = required_value(rotor, "n_b", LOWER, UPPER, SPEEDS)
    scan = np.linspace(0.2, 2.0, 3)
    scan_rates = [float(worst_growth_rate(rotor.replace(n_b=v), SPEEDS).growth_rate) for v in scan]
    assert min(scan_rates) > 0 and scan_rates[1] < min(scan_rates[0], scan_rates[2])  # no stable scan value
    coarse = required_value(rotor, "n_b", 0.2, 2.0, SPEEDS, num=3, spacing="linear")
    assert int(fine.status) == int(coarse.status) == REQUIRED.found
    np.testing.assert_allclose(float(coarse.value), float(fine.value), rtol=1e-5)
    np.testing.assert_allclose(float(coarse.upper_edge), float(fine.upper_edge), rtol=1e-5)
    assert int(coarse.stable_intervals) == 1
