"""The required value with ``limits: true``: the smallest blade damping n_b that keeps the rotor
linearly stable at every speed and its harmonic-balance limit cycles inside the limits, checked
with ``limit_cycles`` and the worst growth rate directly, and through a sweep file.

The rotors: the preset with hydraulic blade dampers (sigma = 0.4) and landing-gear hydraulic
damping m_hx = 0.5, fuselage damping n_x = 0.2 and 0.3; n_b in [0.05, 5] (9 log-spaced values),
8 speeds from 0.5 to 4 Hz. One batched search with limits and one without, compiled once each;
the sweep reuses the search with limits (same batch, same static options).
"""

from __future__ import annotations

import h5py
import jax
import numpy as np
import pytest

from sweep_files import write_yaml
from gr_jax import cli
from gr_jax.analyses.harmonic_balance import limit_cycles
from gr_jax.analyses.required import required_value
from gr_jax.analyses.worst_case import worst_growth_rate
from gr_jax.batching import batch_rotor
from gr_jax.parameters import tang_dowell_1986
from gr_jax.results import REQUIRED

SPEEDS = np.linspace(0.5, 4.0, 8)
LOWER, UPPER, NUM = 0.05, 5.0, 9
N_X = np.array([0.2, 0.3])
LIMITS = {"lag_deg": 2.0, "roll": 0.05}
BASE = tang_dowell_1986(m_hx=0.5)


def search(limits):
    rotors = batch_rotor(BASE, n_x=N_X)
    found = required_value(rotors, "n_b", LOWER, UPPER, SPEEDS, num=NUM, limits=limits, hb_options={} if limits else None)
    return jax.tree_util.tree_map(np.asarray, found)


@pytest.fixture(scope="module")
def both():
    return search(None), search(LIMITS)


def largest_cycles(rotor) -> tuple[float, float]:
    """The largest roll [rad] and physical lag [deg] over every HB branch at the scan speeds."""
    cycles = limit_cycles(rotor, SPEEDS)
    ok = np.asarray(cycles.branches.converged)
    roll = np.where(ok, np.asarray(cycles.branches.theta_x0), 0.0)
    lag = np.rad2deg(np.where(ok, np.asarray(cycles.branches.xi0), 0.0) / float(rotor.kappa[0]))
    return float(roll.max()), float(lag.max())


def within_limits(rotor) -> bool:
    roll, lag = largest_cycles(rotor)
    return roll <= LIMITS["roll"] and lag <= LIMITS["lag_deg"]


def test_the_limits_never_lower_the_required_value(both):
    plain, limited = both
    assert plain.status.tolist() == limited.status.tolist() == [REQUIRED.found, REQUIRED.found]
    # Both bisect to 1e-6 relative: a value no lower than the plain one, up to that.
    assert np.all(limited.value >= plain.value * (1 - 2e-6))
    assert np.all(limited.limit_ratio <= 1.0) and np.all(np.isnan(plain.limit_ratio))


def test_at_the_value_the_cycles_are_within_the_limits_and_just_below_not(both):
    """At the reported value the rotor is stable at every speed and its largest HB cycle at every
    scan speed is within the limits; at 1e-3 below it (1000 times the bisection's tolerance) some
    cycle exceeds a limit or the rotor is unstable somewhere. (These rotors' cycles grow only
    where the trivial state is unstable: the hydraulic dampers damp more at larger amplitude, so
    here the binding condition below the value is the instability.)"""
    _, limited = both
    for i, n_x in enumerate(N_X):
        rotor = BASE.replace(n_x=float(n_x))
        at, below = rotor.replace(n_b=float(limited.value[i])), rotor.replace(n_b=float(limited.value[i]) * (1 - 1e-3))
        assert within_limits(at)
        assert float(worst_growth_rate(at, SPEEDS).growth_rate) <= 0.0
        assert not within_limits(below) or float(worst_growth_rate(below, SPEEDS).growth_rate) > 0.0


def test_the_limit_ratio_is_the_largest_cycle_over_its_limit():
    """Below the required value (n_b = 0.1, n_x = 0.2: unstable, with cycles of ~0.1-0.4 rad at
    1.5 and 2 Hz) the criterion's cycle term is the largest amplitude over its limit, its speed
    the one of that cycle: against limit_cycles directly."""
    from gr_jax.analyses.required import limit_ratio

    rotor = BASE.replace(n_x=0.2, n_b=0.1)
    roll, lag = largest_cycles(rotor)
    assert roll > LIMITS["roll"]
    ratio, at = limit_ratio(rotor, SPEEDS, tuple(LIMITS.items()), ())
    # The same cycles (same seeds, same Newton tolerance): equal to rounding.
    np.testing.assert_allclose(float(ratio), max(roll / LIMITS["roll"], lag / LIMITS["lag_deg"]), rtol=1e-12)
    cycles = limit_cycles(rotor, np.array([float(at)]))
    ok = np.asarray(cycles.branches.converged)
    at_speed = max(np.where(ok, np.asarray(cycles.branches.theta_x0), 0.0).max() / LIMITS["roll"],
                   np.rad2deg(np.where(ok, np.asarray(cycles.branches.xi0), 0.0).max() / float(rotor.kappa[0]))
                   / LIMITS["lag_deg"])
    np.testing.assert_allclose(at_speed, float(ratio), rtol=1e-9)


def test_a_sweep_with_limits_writes_the_limit_ratio(tmp_path, both):
    _, limited = both
    config = {
        "model": {"preset": "tang_dowell_1986", "params": {"m_hx": 0.5}},
        "grid": {"Omega": SPEEDS.tolist(), "n_x": N_X.tolist()},
        "analyses": {"hb": {}, "required": {"parameter": "n_b", "lower": LOWER, "upper": UPPER, "num": NUM,
                                            "limits": True}},
        "limits": LIMITS,
        "output": str(tmp_path / "req.h5"),
    }
    path = write_yaml(tmp_path / "req.yaml", config)
    assert cli.main(["run", path]) == 0
    with h5py.File(tmp_path / "req.h5") as f:
        group = f["required"]
        np.testing.assert_array_equal(group["n_b"][()], limited.value)
        np.testing.assert_array_equal(group["limit_ratio"][()], limited.limit_ratio)
        assert group["limit_ratio"].attrs["units"] == "1"
        assert group.attrs["limits"] and group.attrs["limit_lag_deg"] == LIMITS["lag_deg"]
        assert "cycles at the scan speeds" in group.attrs["method"]
