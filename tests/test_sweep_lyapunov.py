"""The Lyapunov analysis inside a sweep: the stored exponent is the direct call's; plot options."""

import numpy as np
import pytest

from gr_jax.analyses.lyapunov import LyapunovOptions, largest_lyapunov
from gr_jax.cli import main
from gr_jax.parameters import tang_dowell_1986
from gr_jax.plots.from_file import load_sweep_data
from gr_jax.sweep.spec import ConfigError, parse_spec

CONFIG = """
title: tiny Lyapunov sweep
model: {preset: tang_dowell_1986, blade_damper: hydraulic, geometry: exact, params: {m_hx: 0.5, sigma: 0.4}}
grid:
  kappa: [0.1, 3.0]
  Omega: [1.78, 2.2]
analyses:
  lyapunov: {t_transient: 10.0, t_record: 20.0, dt: 0.01, renorm_interval: 0.1, n_blocks: 4, theta_x0: 0.1}
output: OUT
plots: [{kind: lyapunov, x: kappa, curves: Omega}]
run: {chunk_size: 3}
"""
SETTINGS = LyapunovOptions(t_transient=10.0, t_record=20.0, dt=0.01, renorm_interval=0.1, n_blocks=4)


def test_sweep_stores_the_direct_exponent(tmp_path):
    out = tmp_path / "lyap.h5"
    config = tmp_path / "lyap.yaml"
    config.write_text(CONFIG.replace("OUT", str(out)))
    assert main(["run", str(config), "--quiet", "--plots", str(tmp_path / "plots")]) == 0
    data = load_sweep_data(str(out))
    exponent = data.fields["lyapunov/exponent"]
    assert exponent.shape == (2, 2) and np.all(np.isfinite(exponent))
    base = tang_dowell_1986(geometry="exact", m_hx=0.5, sigma=0.4)
    # The padded last chunk (chunk size 3 on 4 points) holds the point (kappa 3, 2.2 Hz).
    for (i, kappa), (j, omega) in [((0, 0.1), (0, 1.78)), ((1, 3.0), (1, 2.2))]:
        direct = largest_lyapunov(base.replace(kappa=kappa), omega, 0.1, options=SETTINGS)
        # The same fixed-step scan in a vmapped batch: equal up to XLA's batched rounding.
        np.testing.assert_allclose(exponent[i, j], float(direct.exponent), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(data.fields["lyapunov/stderr"][i, j], float(direct.stderr), rtol=1e-9, atol=1e-12)
    assert data.fields["lyapunov/lines_present"].shape == (2, 2, 5)
    assert np.all(data.fields["map/regime"] == -1)  # no linear / hb / ode: no regime
    assert (tmp_path / "plots" / "lyap_lyapunov.png").stat().st_size > 10_000


@pytest.mark.parametrize("mutation, message", [
    ("{kind: lyapunov, x: kappa, curves: Omega}", None),
    ("{kind: lyapunov, x: sigma}", "plots[0].x: must be one of kappa, Omega, got 'sigma'"),
    ("{kind: lyapunovv}", "plots[0].kind: must be one of"),
    ("{x: kappa}", "plots[0].kind: missing"),
    ("{kind: lyapunov, colour: red}", "plots[0].colour: unknown key"),
])
def test_plot_entries_are_validated(mutation, message):
    text = CONFIG.replace("OUT", "x.h5").replace("{kind: lyapunov, x: kappa, curves: Omega}", mutation)
    if message is None:
        spec = parse_spec(text)
        assert spec.plots == (("lyapunov", {"x": "kappa", "curves": "Omega"}),)
        return
    with pytest.raises(ConfigError) as info:
        parse_spec(text)
    assert str(info.value).startswith(message)


def test_lyapunov_steps_must_divide():
    text = CONFIG.replace("OUT", "x.h5").replace("renorm_interval: 0.1", "renorm_interval: 0.015")
    with pytest.raises(ConfigError, match=r"^analyses.lyapunov.renorm_interval: must be a whole number of steps"):
        parse_spec(text)
