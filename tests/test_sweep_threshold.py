"""Disturbance thresholds in a sweep: stored per column, equal to the direct bisection, and
consistent with the basin the same sweep integrates point by point."""

import dataclasses

import jax.numpy as jnp
import numpy as np

from gr_jax.analyses import thresholds as th
from gr_jax.cli import main
from gr_jax.parameters import tang_dowell_1986
from gr_jax.plots.from_file import load_sweep_data
from gr_jax.sweep.regimes import LIMIT_CYCLE, STABLE
from sweep_files import write_yaml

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
    # the sweep must reproduce what it measured with exact friction (docs/thresholds.md, 26
    # halvings): 0.32460 at 1.78 Hz and 0.49100 at 2.2 Hz. A 12-step bracket over [0.05, 1] is
    # 2.3e-4 wide.
    assert abs(stored[0] - 0.32460) < 3e-4 and abs(stored[1] - 0.49100) < 3e-4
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


# --------------------------------------------------------------------------------------------
# Exact friction in sweeps: the user's sweep, and the friction model each output names

USER_SWEEP = {
    "model": {"blade_damper": "dry_friction", "params": {"m_db": 0.02}},
    "grid": {"Omega": [1.78], "theta_x0": [0.1, 0.2, 0.3, 0.4, 0.6]},
    "analyses": {"hb": {}, "ode": {"t_end": 130.0, "window": 32.0}},
}


def test_the_dry_friction_basin_sweep_with_exact_friction(tmp_path, capsys):
    """The sweep a user ran on a dry-friction rotor at 1.78 Hz (default integration: tsit5
    adaptive, exact stick-slip friction): finite amplitudes everywhere, and the threshold between
    0.2 and 0.3 rad. Below it the blades stick and the fuselage keeps only the 1/rev response to
    the stuck, unequal lag angles (a stuck rotor is unbalanced: ~1e-3 rad at lambda = Omega);
    above it every disturbance reaches the same large cycle, whirling at the frequency of the
    harmonic-balance large cycle."""
    from gr_jax.storage import read_sweep
    from gr_jax.sweep.compute import compute_sweep
    from gr_jax.sweep.spec import load_spec

    config = tmp_path / "basin.yaml"
    out = tmp_path / "basin.h5"
    write_yaml(config, {**USER_SWEEP, "output": str(out)})
    assert main(["run", str(config), "--no-plots", "--quiet"]) == 0
    data = read_sweep(out)
    status = data["ode/status"][0]
    assert np.all(status <= 2), status  # reached t_end: settled, growing or decaying, never failed
    amp, lam = data["ode/theta_x_amp"][0], data["ode/lam"][0]
    assert np.all(np.isfinite(amp)) and np.all(np.isfinite(data["ode/xi_amp"])), amp
    small, large = amp[:2], amp[2:]
    # 0.1 and 0.2 decay by more than 100x to the stuck rotor's 1/rev response: lambda = Omega to
    # a fraction of the spectrum's bin (32 s window zero-padded 4x: 1/128 Hz).
    assert np.all(small < 1e-2), small
    np.testing.assert_allclose(lam[:2], 1.78, atol=1 / 128)
    # 0.3, 0.4, 0.6: the one large cycle (6.883 rad measured with the default rtol 1e-8), the
    # same from each disturbance to 1e-3, whirling at harmonic balance's large-cycle frequency.
    assert np.all((large > 6.8) & (large < 7.0)), large
    assert np.ptp(large) < 1e-3 * large.mean(), large
    hb_amp, hb_lam = data["hb/theta_x0"][0, 0], data["hb/lam"][0, 0]
    large_cycle = int(np.nanargmax(hb_amp))
    np.testing.assert_allclose(lam[2:], hb_lam[large_cycle], atol=1 / 128)
    # Harmonic balance's threshold cycle (the unstable one) lies in the bracket too.
    assert 0.2 < np.nanmin(hb_amp) < 0.3, hb_amp
    # The map shows the threshold: held by friction (stable) below it, the large cycle above.
    np.testing.assert_array_equal(data["map/regime"][0], [STABLE, STABLE, LIMIT_CYCLE, LIMIT_CYCLE, LIMIT_CYCLE])
    # The file, compute_sweep and gr-jax info say which friction model was used.
    assert data.group_attrs["ode"] == {"friction": "stick_slip", "stick_band": 1e-6}
    assert compute_sweep(load_spec(str(config))).group_attrs["ode"] == data.group_attrs["ode"]
    capsys.readouterr()
    assert main(["info", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[lines.index("  ode:") + 1] == "    friction: stick_slip (exact stick and slip, stick band 1e-06 rad/s)"


def test_the_threshold_stage_takes_the_sections_friction_model(monkeypatch):
    """analyses.threshold's stick_band or sign_smoothing replaces the friction model of the
    threshold defaults (whatever THRESHOLD_OPTIONS has), reaches the bisection's integration
    options, and its time-integrated datasets say which model it used."""
    from types import SimpleNamespace

    from gr_jax.sweep import thresholds as sweep_thresholds
    from gr_jax.sweep.spec import sweep_spec

    seen = {}

    def bisection(batch, Omega, *, options, hb_result):
        seen["options"] = options
        n = Omega.shape[0]
        return SimpleNamespace(threshold=np.full(n, 0.3), lower=np.full(n, 0.2), upper=np.full(n, 0.4),
                               status=np.zeros(n), edge_amplitude=np.full(n, 0.25))

    monkeypatch.setattr(th, "hb_threshold", lambda batch, Omega: SimpleNamespace(
        exists=np.ones(Omega.shape, bool), theta_x0=np.full(Omega.shape, 0.25)))
    monkeypatch.setattr(th, "disturbance_threshold", bisection)
    model = {"blade_damper": "dry_friction", "params": {"m_db": 0.02}}
    cases = [({"stick_band": 1e-5}, None, 1e-5, {"friction": "stick_slip", "stick_band": 1e-5}),
             ({"sign_smoothing": 0.02}, 0.02, None, {"friction": "smoothed", "sign_smoothing": 0.02})]
    for section, smoothing, band, attrs in cases:
        spec = sweep_spec(model, {"Omega": [1.78]}, {"threshold": {"n_bisect": 3, "t_end": 40.0, **section}})
        sweep_thresholds.threshold_chunk(spec, {"Omega": np.array([1.78])})
        integration = seen["options"].integration
        assert (integration.sign_smoothing, integration.stick_band) == (smoothing, band)
        assert integration.t_end == 40.0 and integration.gear_friction is False  # m_dx = 0 on the whole grid
        assert seen["options"].n_bisect == 3
        fields = {f.name: dict(f.attrs) for f in sweep_thresholds.threshold_stage(spec).fields}
        for name in ("threshold", "lower", "upper", "cycle_amplitude"):
            assert {k: fields[name][k] for k in attrs} == attrs, name
        for name in ("status", "hb_threshold", "hb_applies"):
            assert "friction" not in fields[name], name
    # Without either, the defaults' own model (exact or smoothed, as THRESHOLD_OPTIONS says).
    spec = sweep_spec(model, {"Omega": [1.78]}, {"threshold": {}})
    sweep_thresholds.threshold_chunk(spec, {"Omega": np.array([1.78])})
    assert seen["options"].integration == dataclasses.replace(th.THRESHOLD_OPTIONS, gear_friction=False)
