"""Defaults never fail: every damper law, fuselage and geometry, integrated with the default
options of a sweep's ``analyses.ode: {}`` (tsit5 adaptive, rtol 1e-8, atol 1e-10, t_end 130 s,
window 32 s, from theta_x0 = 0.1 rad), inside the linear unstable band, at its edge and outside.

Exact friction (stick and slip, ``models.stick_slip``) is the default wherever the rotor has a
friction element; a sticking element makes the right-hand side switch, which an adaptive
controller has to resolve at every stick and break-away. None of these trajectories may end in
a solver failure (max_steps reached, a step size collapsed) or a NaN, and every trajectory that
reaches t_end (status settled, growing or decaying) has finite amplitudes. Leaving the 100 rad
bound (unbounded) is a legitimate outcome inside the band for the laws that cannot bound the
linear instability (viscous, gear friction).

The damper laws, with their coefficients (values of the order the docs and tests use for each law):

- blade viscous: n_b only; the gear without its hydraulic damper (m_hx = m_hz = 0), so the rotor
  is linear;
- blade hydraulic: sigma 0.4 (the paper's Fig. 4);
- blade dry friction: m_db 0.02 (the user's sweep: threshold 0.2-0.3 rad at 1.78 Hz);
- blade combined: sigma 0.4, m0 0.05, d 0.02;
- blade hydraulic + dry: sigma 0.4, m_db 0.02;
- gear hydraulic: blade viscous, m_hx 0.5 (the preset's; m_hz 0.5 with pitch);
- gear friction: blade viscous, no gear hydraulic, m_dx 0.02 (and m_dz 0.02 with pitch): the
  fuselage's own stick-slip elements, one or two.

The blade laws keep the preset's gear (m_hx 0.5), as a user's sweep of them does. Blade viscous
and gear hydraulic have the same structure (they differ in m_hx, m_hz only), so they are one
batch and one compilation: 36 compiled calls for the 42 combinations, each one vmapped solve of
the three rotor speeds (and of the two laws where batched).

Quadratic geometry's mass matrix turns singular at a finite lag (its roll entry
1 - (2 eps1 eps2 / N) sum_k R_k^2 with R_k = sin psi_k + cos psi_k xi~_k / kappa reaches zero at a
physical lag of ~1.8 rad): a rotor without a gear hydraulic damper reaches it inside the band,
and the integration stops it there as unbounded (``mass_matrix_degenerate``) instead of spending
max_steps on diverging accelerations.

Rotor speeds. The linear analysis linearises about rest, where the hydraulic laws have zero
slope and dry friction has no linearisation (``analyses.linear``), so every law has the same
band, that of the viscous coefficients n_b, n_x (n_z): 1.1083-2.6273 Hz with the roll fuselage,
0.8455-3.0381 Hz with roll and pitch (``unstable_bands`` of the preset; checked below by the
sign of the growth rate on either side of the upper edge). Inside: 1.78 Hz, the paper's speed,
well inside both bands (growth rate 0.15 / 0.20 Hz). At the edge: the upper edge, where the
growth rate is zero and a linear rotor neither grows nor decays (the slowest settling of all,
and the fastest rotor of the band). Outside: 0.5 Hz above the upper edge, where rest is linearly
stable and every law stays bounded (status settled or decaying). Most decay to rest or to the
stuck rotor's ~1e-3 rad 1/rev response; gear friction alone (no gear hydraulic) settles on a
0.158 rad cycle at lambda = 1.62 Hz in roll (the same to 1e-3 with rtol 1e-10, with
sign_smoothing 1e-3 and with rk4 at dt = 0.002 s: the model's, not the integrator's).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses.linear import growth_rate
from gr_jax.analyses.time_integration import DEFAULT_STICK_BAND, IntegrationOptions, simulate
from gr_jax.parameters import GEOMETRIES, tang_dowell_1986
from gr_jax.results import INTEGRATION
from gr_jax.sweep.spec import gear_friction, integration_options, sweep_spec

#: Upper edge of the linear unstable band [Hz] per fuselage (``unstable_bands(preset, 0.5, 4.0)``,
#: edge error 3e-7 Hz).
UPPER_EDGE = {"roll": 2.627253, "roll_pitch": 3.038116}
INSIDE = 1.78
#: Beyond the upper edge [Hz]: linearly stable.
OUTSIDE_BY = 0.5


def speeds(fuselage: str) -> np.ndarray:
    """Inside the band, at its upper edge, outside [Hz]."""
    edge = UPPER_EDGE[fuselage]
    return np.array([INSIDE, edge, edge + OUTSIDE_BY])


#: structure -> laws: name -> (blade_damper, overrides). Laws in one structure share a compilation.
STRUCTURES = {
    "viscous": {
        "blade_viscous": ("viscous", {"m_hx": 0.0, "m_hz": 0.0}),
        "gear_hydraulic": ("viscous", {"m_hx": 0.5, "m_hz": 0.5}),
    },
    "hydraulic": {"blade_hydraulic": ("hydraulic", {"sigma": 0.4})},
    "dry_friction": {"blade_dry_friction": ("dry_friction", {"m_db": 0.02})},
    "combined": {"blade_combined": ("combined", {"sigma": 0.4, "m0": 0.05, "d": 0.02})},
    "hydraulic_dry": {"blade_hydraulic_dry": ("hydraulic_dry", {"sigma": 0.4, "m_db": 0.02})},
    "gear_friction": {"gear_friction": ("viscous", {"m_hx": 0.0, "m_hz": 0.0, "m_dx": 0.02, "m_dz": 0.02})},
}
#: Laws with a friction element (exact stick-slip friction by default).
FRICTION_LAWS = ("blade_dry_friction", "blade_hydraulic_dry", "gear_friction")
assert sum(len(laws) for laws in STRUCTURES.values()) == 7


def law_rotor(blade_damper: str, overrides: dict, fuselage: str, geometry: str):
    """The preset rotor of a law (pitch coefficients dropped for the roll fuselage)."""
    pitch_only = ("m_hz", "m_dz")
    values = {k: v for k, v in overrides.items() if fuselage == "roll_pitch" or k not in pitch_only}
    return tang_dowell_1986(blade_damper=blade_damper, fuselage=fuselage, geometry=geometry, **values)


def default_ode_options(rotor, fuselage: str) -> IntegrationOptions:
    """The options of a sweep of ``rotor`` with ``analyses.ode: {}`` (validated as a sweep:
    the model's values and the grid of rotor speeds)."""
    spec = sweep_spec(rotor, {"Omega": speeds(fuselage)}, {"ode": {}})
    assert spec.analyses["ode"] == {}
    return integration_options(spec.analyses["ode"], gear_friction(spec.base_params, spec.axes))


def test_the_speeds_are_inside_at_the_edge_and_outside_the_linear_band():
    """Growth rates [Hz] of the preset's linearisation (the same for every law): positive at
    1.78 Hz, zero at the upper edge to the edge's accuracy (the slope there is ~ -0.3 Hz/Hz, so
    1e-5 Hz is 3e-5 Hz of rotor speed), changing sign within 1e-3 Hz of it, negative outside."""
    for fuselage in ("roll", "roll_pitch"):
        edge = UPPER_EDGE[fuselage]
        at = jnp.asarray([INSIDE, edge - 1e-3, edge, edge + 1e-3, edge + OUTSIDE_BY])
        inside, below, on, above, outside = np.asarray(growth_rate(tang_dowell_1986(fuselage=fuselage), at))
        assert inside > 0.1 and below > 0 and abs(on) < 1e-5 and above < 0 and outside < 0, fuselage


COMBINATIONS = [pytest.param(structure, fuselage, geometry, id=f"{structure}-{fuselage}-{geometry}")
                for structure in STRUCTURES for fuselage in ("roll", "roll_pitch") for geometry in GEOMETRIES]


@pytest.mark.parametrize("structure, fuselage, geometry", COMBINATIONS)
def test_default_integration_never_fails(structure, fuselage, geometry):
    laws = STRUCTURES[structure]
    rotors = [law_rotor(*law, fuselage, geometry) for law in laws.values()]
    options = default_ode_options(rotors[-1], fuselage)
    assert options == IntegrationOptions(gear_friction=options.gear_friction)  # the defaults, nothing else
    # One batch: (law, speed), laws of one structure stacked on a leading axis.
    batch = rotors[0] if len(rotors) == 1 else _stack(rotors)
    Omega = jnp.asarray(speeds(fuselage)) if len(rotors) == 1 else jnp.asarray(speeds(fuselage))[None, :]
    summary = simulate(batch, Omega, 0.1, 0.0, options=options)
    status = np.asarray(summary.status).reshape(len(rotors), 3)
    where = {name: dict(zip(("inside", "edge", "outside"), row.tolist())) for name, row in zip(laws, status)}
    assert np.all(status != INTEGRATION.solver_failure), where
    assert np.all(status != INTEGRATION.nan), where
    assert np.all(np.isin(status, [INTEGRATION.settled, INTEGRATION.growing, INTEGRATION.decaying,
                                   INTEGRATION.unbounded])), where
    reached = status <= INTEGRATION.decaying
    amplitudes = {
        "theta_x": np.asarray(summary.theta_x_amplitude).reshape(len(rotors), 3),
        "theta_z": np.asarray(summary.theta_z_amplitude).reshape(len(rotors), 3),
        "lag": np.asarray(summary.lag_amplitude).reshape(len(rotors), 3, -1).max(axis=-1),
        "lam": np.asarray(summary.lam).reshape(len(rotors), 3),
        "growth_ratio": np.asarray(summary.growth_ratio).reshape(len(rotors), 3),
    }
    for name, values in amplitudes.items():
        assert np.all(np.isfinite(values[reached])), (name, where, values)
    # Below the bound: a trajectory that reached t_end stayed within 100 rad.
    assert np.all(amplitudes["theta_x"][reached] <= options.bound), amplitudes["theta_x"]
    # Outside the band every law decays to rest or a small response (nothing drives it there).
    assert np.all(status[:, 2] <= INTEGRATION.decaying), where
    # Exact friction wherever the rotor has a friction element (the default), none elsewhere.
    band = np.asarray(summary.stick_band).reshape(len(rotors), 3)
    for row, name in zip(band, laws):
        expected = DEFAULT_STICK_BAND if name in FRICTION_LAWS else 0.0
        assert np.all(row == expected), (name, row)
    assert np.all(np.asarray(summary.sign_smoothing) == 0.0)


def _stack(rotors):
    """A batch of rotors of one structure (leading axis, then a trailing speed axis of 1)."""
    import jax

    return jax.tree_util.tree_map(lambda *leaves: jnp.stack(leaves)[:, None], *rotors)
