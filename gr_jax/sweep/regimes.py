"""What happens at a grid point, as one integer code: the regime of the stability map.

Rules, first match wins:
1. failed: the time integration failed (solver failure or NaN), or neither harmonic balance nor
   time integration could say anything (harmonic balance alone with no converged Newton seed
   inside the linear band counts as ``unbounded``, see 4).
2. Without time integration, disturbance_dependent: harmonic balance finds more than one limit
   cycle (a small unstable one, the threshold, and a larger one: dry friction, a subcritical
   fold), or finds one where the linear analysis says the rest state is stable. Two
   attractors coexist and the disturbance decides which one the rotor reaches: rest or a
   limit cycle where the rest state is linearly stable; where it is unstable (dry friction
   inside the linear band, whose small-amplitude stickiness the linear analysis ignores), the
   rest state held by friction or a limit cycle.
3. With time integration, what happened from the point's disturbance: unbounded (left the
   bound, or still growing at t_end), limit_cycle (settled with a non-zero amplitude) or stable
   (at rest, decaying, or held by friction: every blade stuck through the final window, where
   the fuselage keeps only the forced 1/rev response of the unequal stuck lags, ~1e-3 rad). A
   basin map over theta_x0 shows the disturbance dependence itself.
4. Without it: stable (linearly stable, no limit cycle), limit_cycle (a limit cycle found) or
   unbounded (linearly unstable and no limit cycle: nothing bounds the growth).

Harmonic balance keeps only the regressing whirl, so its onset lies about 1 % off the exact
multiblade boundary (docs/model.md section 6; at the preset below both edges of the band, so outside
it at the lower edge): in a map without time integration, a thin strip where the rest state is
stable shows as disturbance_dependent (a tiny harmonic-balance cycle beside a stable
rest state). Time integration, where it runs, decides such points.
"""

from __future__ import annotations

import jax.numpy as jnp

from ..results import INTEGRATION

STABLE, LIMIT_CYCLE, UNBOUNDED, DISTURBANCE_DEPENDENT, FAILED = 0, 1, 2, 3, 4
NAMES = ("stable", "limit_cycle", "unbounded", "disturbance_dependent", "failed")
FLAGS = tuple(enumerate(NAMES))
DESCRIPTION = ("regime of the point: " + ", ".join(f"{i} {n}" for i, n in FLAGS)
               + " (-1: not computed); rules in gr_jax.sweep.regimes")
#: A time-integration amplitude below this [rad] is at rest; so is a rotor whose blades' lag
#: oscillation (``SimulationSummary.lag_motion``, 0 for a stuck blade) is below it.
REST_AMPLITUDE = 1e-4


def classify(linear=None, hb=None, ode=None):
    """Regime code of one point from the results of the analyses that ran (None: not run).

    -1 when none of linear, hb or ode ran (a Lyapunov-only sweep has no regime).
    """
    if linear is None and hb is None and ode is None:
        return jnp.asarray(-1, dtype=jnp.int32)
    code = jnp.asarray(FAILED, dtype=jnp.int32)
    if ode is not None:
        status = ode.status
        at_rest = ode.theta_x_amplitude < REST_AMPLITUDE
        if ode.lag_motion is not None:
            at_rest = at_rest | (jnp.max(ode.lag_motion, axis=-1) < REST_AMPLITUDE)
        code = jnp.where((status == INTEGRATION.settled) & at_rest, STABLE, code)
        code = jnp.where(status == INTEGRATION.decaying, STABLE, code)
        code = jnp.where((status == INTEGRATION.settled) & ~at_rest, LIMIT_CYCLE, code)
        code = jnp.where((status == INTEGRATION.unbounded) | (status == INTEGRATION.growing), UNBOUNDED, code)
        code = jnp.where((status == INTEGRATION.solver_failure) | (status == INTEGRATION.nan), FAILED, code)
    elif hb is not None:
        has_cycle = hb.n_branches > 0
        code = jnp.where(has_cycle, LIMIT_CYCLE, STABLE if linear is None else code)
        if linear is not None:
            code = jnp.where(~has_cycle & linear.stable, STABLE, code)
            code = jnp.where(~has_cycle & ~linear.stable, UNBOUNDED, code)
    elif linear is not None:
        code = jnp.where(linear.stable, STABLE, UNBOUNDED)
    if hb is not None and ode is None:
        several = hb.n_branches > 1
        coexist = (hb.n_branches > 0) & (linear.stable if linear is not None else False)
        failed = code == FAILED
        code = jnp.where((several | coexist) & ~failed, DISTURBANCE_DEPENDENT, code)
    return code
