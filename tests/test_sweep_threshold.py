"""Disturbance thresholds in a sweep: stored per column, equal to the direct bisection, and
consistent with the basin the same sweep integrates point by point."""

import jax.numpy as jnp
import numpy as np

from gr_jax.analyses import thresholds as th
from gr_jax.cli import main
from gr_jax.parameters import tang_dowell_1986
from gr_jax.plots.from_file import load_sweep_data
from gr_jax.sweep.regimes import LIMIT_CYCLE, STABLE

CONFIG = """
model: {preset: tang_dowell_1986, blade_damper: dry_friction, params: {m_db: 0.025, m_hx: 0.5}}
grid:
  Omega: [1.78, 2.2]
  theta_x0: [0.30, 0.35]
analyses:
  hb: {}
  ode: {t_end: 100.0, window: 20.0, sign_smoothing: 0.01, bound: 100.0}
  threshold: {n_bisect: 12, lower: 0.05, upper: 1.0}
output: OUT
plots: [map]
"""


def test_thresholds_in_a_sweep(tmp_path):
    out = tmp_path / "basin.h5"
    config = tmp_path / "basin.yaml"
    config.write_text(CONFIG.replace("OUT", str(out)))
    assert main(["run", str(config), "--quiet", "--plots", str(tmp_path / "plots")]) == 0
    data = load_sweep_data(str(out))
    threshold = data.attrs["threshold"]
    assert threshold["axis"] == "Omega"
    stored = np.asarray(threshold["threshold"])

    params = tang_dowell_1986(blade_damper="dry_friction", m_db=0.025, m_hx=0.5)
    omega = jnp.asarray([1.78, 2.2])
    hb = th.hb_threshold(jax_batch(params, 2), omega)
    np.testing.assert_allclose(threshold["hb_threshold"], np.asarray(hb.theta_x0), rtol=1e-9)
    # The bisection itself is tested against direct simulation in tests/test_thresholds.py; here
    # the sweep must reproduce what it measured (docs/thresholds.md, 26 halvings): 0.32036 at
    # 1.78 Hz and 0.48389 at 2.2 Hz. A 12-step bracket over [0.05, 1] is 2.3e-4 wide.
    assert abs(stored[0] - 0.32036) < 3e-4 and abs(stored[1] - 0.48389) < 3e-4
    assert np.all(np.asarray(threshold["threshold"]) > np.asarray(threshold["hb_threshold"]))
    # The basin the sweep integrated agrees with its own thresholds, point by point: at 1.78 Hz
    # 0.30 decays and 0.35 reaches the large cycle; at 2.2 Hz both lie below the threshold.
    regime = data.fields["map/regime"]
    assert regime[0, 0] == STABLE and regime[0, 1] == LIMIT_CYCLE
    assert regime[1, 0] == STABLE and regime[1, 1] == STABLE
    assert (tmp_path / "plots" / "basin_map.png").stat().st_size > 10_000


def jax_batch(params, n):
    import jax

    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), params)
