"""Branches in a sweep: continuation results stored under /branches, equal to the direct
continuation, with the fold and the stability classes of the preset, and the bifurcation plot."""

import jax.numpy as jnp
import numpy as np

from gr_jax.analyses.harmonic_balance import limit_cycles
from gr_jax.cli import main
from gr_jax.parameters import tang_dowell_1986
from gr_jax.plots.from_file import load_sweep_data

CONFIG = """
model: {preset: tang_dowell_1986, blade_damper: hydraulic, params: {m_hx: 0.5}}
grid:
  Omega: {start: 1.0, stop: 3.0, num: 5}
  sigma: [0.4]
analyses:
  branches: {}
output: OUT
plots: [bifurcation]
"""


def test_branches_in_a_sweep(tmp_path):
    out = tmp_path / "branches.h5"
    config = tmp_path / "branches.yaml"
    config.write_text(CONFIG.replace("OUT", str(out)))
    assert main(["run", str(config), "--quiet", "--plots", str(tmp_path / "plots")]) == 0
    b = load_sweep_data(str(out)).attrs["branches"]
    assert b["axis"] == "sigma"
    n = np.asarray(b["n_points"])
    # One branch from the lower onset through the band and the fold back to the upper onset;
    # the branch from the upper onset retraces it and is dropped.
    assert n[0, 0] > 10 and n[0, 1] == 0
    p, a, stable = b["parameter"][0, 0, : n[0, 0]], b["theta_x0"][0, 0, : n[0, 0]], b["stable"][0, 0, : n[0, 0]]
    # The ends are the harmonic-balance onsets (amplitude 0), the fold is at 2.739329 Hz
    # (Moore-Spence Newton: exact to rounding; tests/test_continuation.py measures it).
    assert a[0] == 0.0 and a[-1] == 0.0
    assert abs(p[0] - 1.0989063) < 1e-6 and abs(p[-1] - 2.5972464) < 1e-6
    folds = np.asarray(b["fold_parameter"][0, 0])
    assert abs(folds[np.isfinite(folds)][0] - 2.739329) < 1e-6
    # Stable before the fold, unstable after it (the small threshold branch), by the slow flow.
    before = np.arange(p.size) < np.nanargmax(p)
    assert np.all(stable[1:][before[1:]]) and not np.any(stable[~before][:-1])
    # Branch points equal point-wise Newton solutions at the same speed.
    params = tang_dowell_1986(sigma=0.4, m_hx=0.5)
    picks = [5, 15, 25]
    direct = limit_cycles(params, jnp.asarray(p[picks]))
    for k, i in enumerate(picks):
        roots = np.asarray(direct.branches.theta_x0[k])
        assert np.nanmin(np.abs(roots - a[i])) < 1e-8
    assert (tmp_path / "plots" / "branches_bifurcation.png").stat().st_size > 10_000
