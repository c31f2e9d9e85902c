"""Each analysis against another that does not share its approximation.

Harmonic balance keeps one harmonic and only the regressing lag whirl; time integration keeps
everything; the multiblade analysis is exact for the linear system. Their differences are the
approximation's, and the tolerances below are sized by it (docs/model.md sections 5-6).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses.harmonic_balance import hb_onset, limit_cycles
from gr_jax.analyses.linear import BandsOptions, unstable_bands
from gr_jax.analyses.time_integration import STATUS_SETTLED, IntegrationOptions, simulate
from gr_jax.parameters import tang_dowell_1986

SPEEDS = np.array([1.4, 1.78, 2.2])  # Hz: low, middle and high in the unstable band


@pytest.fixture(scope="module")
def preset():
    return tang_dowell_1986(sigma=0.4, m_hx=0.5)


@pytest.mark.slow
def test_harmonic_balance_against_time_integration(preset):
    hb = limit_cycles(preset, jnp.asarray(SPEEDS))
    assert np.all(np.asarray(hb.n_branches) == 1), "one limit cycle at each speed (hydraulic damper)"
    theta_hb = np.asarray(hb.branches.theta_x0[:, 0])
    lam_hb = np.asarray(hb.branches.lam[:, 0])

    # 130 s from theta_x(0) = 0.1: the growth rate is >= 0.1 Hz at these speeds, so the cycle is
    # reached well before the final 32 s window (the status proves it: settled).
    options = IntegrationOptions(t_end=130.0, window=32.0)
    ode = jax.vmap(lambda w: simulate(preset, w, 0.1, options=options))(jnp.asarray(SPEEDS))
    assert np.all(np.asarray(ode.status) == STATUS_SETTLED)
    theta_ode = np.asarray(ode.theta_x_amplitude)
    lam_ode = np.asarray(ode.lam)

    # One harmonic misses the higher harmonics of the hydraulic damper moment, which docs/model.md
    # measured at 2-4 % in amplitude and 0.3 % in frequency: 6 % and 2 % leave room for that and
    # no more (a missing factor 1/2 or a wrong damping term moves them by tens of percent).
    np.testing.assert_allclose(theta_ode, theta_hb, rtol=0.06)
    np.testing.assert_allclose(lam_ode, lam_hb, rtol=0.02)
    # Time integration keeps the harmonics harmonic balance drops: its peak is the larger one.
    assert np.all(theta_ode > theta_hb)
    # The lag amplitude: equal blades, and the scaled amplitude of the regressing whirl.
    xi_ode = np.asarray(ode.lag_amplitude)
    np.testing.assert_allclose(xi_ode, np.repeat(np.asarray(hb.branches.xi0[:, :1]), 3, axis=1), rtol=0.06)


def test_harmonic_balance_onset_against_multiblade_boundary(preset):
    bands = unstable_bands(preset, 0.8, 3.2, options=BandsOptions(xtol=1e-9))
    assert int(bands.count) == 1
    lower, upper = (float(x) for x in np.asarray(bands.edges[0]))
    # The preset's linear band (docs/model.md section 7).
    assert lower == pytest.approx(1.11, abs=0.01) and upper == pytest.approx(2.63, abs=0.01)

    onset = hb_onset(preset)
    speeds = np.asarray(onset.Omega)[np.asarray(onset.converged)]
    assert speeds.size == 2
    # Harmonic balance keeps only the regressing whirl, so its onset is about 1 % off the exact
    # boundary (docs/model.md section 6); 2 % is that error with a margin, far below the band width.
    assert speeds[0] == pytest.approx(lower, rel=0.02)
    assert speeds[1] == pytest.approx(upper, rel=0.02)
    # And it is an onset: a limit-cycle branch shrinks to zero amplitude there. At the lower edge
    # the branch grows into the band; at the upper edge it is subcritical (it bends outwards and
    # folds back at ~2.73 Hz), so the small cycle lives just above the onset.
    near = limit_cycles(preset, jnp.asarray([speeds[0] + 1e-3, speeds[1] + 1e-3]))
    smallest = np.asarray(jnp.nanmin(near.branches.theta_x0, axis=-1))
    assert np.all(smallest < 0.01)
