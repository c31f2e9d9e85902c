"""The parameter pytree: validation names the parameter and value; values are dynamic, structure static."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.parameters import (
    TANG_DOWELL_1986_ASSUMED,
    in_seconds,
    linearized,
    require_cyclic_rotor,
    tang_dowell_1986,
)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (dict(n_b=-0.01), "n_b: must be >= 0"),
        (dict(m_hx=-0.5), "m_hx: must be >= 0"),
        (dict(sigma=-0.4), "sigma: must be >= 0"),
        (dict(n_x=float("nan")), "n_x: must be a finite number, got nan"),
        (dict(P_x=float("inf")), "P_x: must be a finite number"),
        (dict(P_x=0.0), "P_x: must be > 0"),
        (dict(kappa=0.0), "kappa: must be > 0"),
        (dict(eps1=0.5, eps2=2.0), "eps1*eps2: must be < 1"),
        (dict(eps1=1.0), "eps1*eps2: must be < 1"),
        (dict(fuselage="roll_pitch", eps3=5.0), "eps1*eps3: must be < 1"),
        (dict(N=2, eps2=2.1), "eps1*eps2: must be < 0.5"),
        (dict(blade_damper="magnetorheological"), "blade_damper: unknown damper type 'magnetorheological'"),
        (dict(geometry="cubic"), "geometry: unknown geometry 'cubic'"),
        (dict(fuselage="yaw"), "fuselage: unknown fuselage model 'yaw'"),
        (dict(N=0), "N: must be a positive integer"),
        (dict(N=2.5), "N: must be a positive integer"),
        (dict(m_db=0.1), "m_db: blade_damper='hydraulic' does not use m_db"),
        (dict(sigma=[0.4, 0.4]), "sigma: per-blade values need 3 entries"),
        (dict(sigmaa=0.4), "sigmaa: not a model parameter (did you mean 'sigma'?)"),
        (dict(blade_damper="combined", sigma=0.0, m0=1.0, d=0.1), "sigma: the combined damper needs sigma > 0"),
    ],
)
def test_invalid_input_names_parameter_and_value(overrides, message):
    with pytest.raises(ValueError) as info:
        tang_dowell_1986(**overrides)
    assert message in str(info.value)


def test_negative_per_blade_value_is_reported():
    with pytest.raises(ValueError, match=r"sigma: must be >= 0.*-0\.1"):
        tang_dowell_1986(sigma=[0.4, -0.1, 0.4])


def test_replace_validates_like_construction():
    params = tang_dowell_1986()
    with pytest.raises(ValueError, match="n_x: must be >= 0"):
        params.replace(n_x=-1.0)
    with pytest.raises(ValueError, match="omega: not a model parameter"):
        params.replace(omega=1.0)


def test_cyclic_rotor_requirement_names_N():
    with pytest.raises(ValueError, match="N: .* needs N >= 3 blades.*N=2"):
        require_cyclic_rotor(tang_dowell_1986(N=2), "the multiblade analysis")


def test_preset_values_and_assumptions():
    params = tang_dowell_1986()
    assert params.N == 3 and params.fuselage == "roll" and params.geometry == "linear"
    for name, value in dict(n_b=0.03067, n_x=0.0315, P_x=1.03, m_hx=0.5, m_dx=0.0, eps1=0.244, eps2=1.0).items():
        assert np.all(np.asarray(getattr(params, name)) == value)  # per-blade ones on every blade
    assert float(params.nu0[0]) == 0.4213 and "nu0" in TANG_DOWELL_1986_ASSUMED
    assert "kappa" in TANG_DOWELL_1986_ASSUMED
    # nu0 is assumed so that the Coleman critical speed P_x / (1 - nu0) is the paper's 1.78 Hz.
    assert abs(1.03 / (1.0 - 0.4213) - 1.78) < 1e-3
    np.testing.assert_array_equal(params.sigma, [0.4, 0.4, 0.4])
    # A damper law switch zeroes the preset's coefficients it does not use.
    dry = tang_dowell_1986(blade_damper="dry_friction", m_db=0.2)
    np.testing.assert_array_equal(dry.sigma, 0.0)
    np.testing.assert_array_equal(dry.m_db, 0.2)


def test_per_blade_values():
    params = tang_dowell_1986(sigma=[0.4, 0.4, 0.0])
    np.testing.assert_array_equal(params.sigma, [0.4, 0.4, 0.0])
    assert params.sigma.dtype == jnp.float64


def test_values_are_dynamic_structure_is_static():
    params = tang_dowell_1986()
    leaves = jax.tree_util.tree_leaves(params)
    assert all(isinstance(x, jax.Array) and x.dtype == jnp.float64 for x in leaves)

    @eqx.filter_jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def total_damping(p):
        return p.n_b + p.n_x + jnp.sum(p.sigma)

    for sigma in (0.1, 0.2, 0.3):
        total_damping(params.replace(sigma=sigma))
    with pytest.raises(RuntimeError, match="traced 2 times"):
        total_damping(params.replace(geometry="exact"))  # structure change: a new trace


def test_vmap_over_parameter_values():
    params = tang_dowell_1986()
    sigmas = jnp.linspace(0.0, 1.0, 5)
    batch = jax.vmap(lambda s: params.replace(sigma=s))(sigmas)
    assert batch.sigma.shape == (5, 3)
    np.testing.assert_allclose(batch.sigma[:, 0], sigmas)


def test_seconds_conversion():
    params = tang_dowell_1986(blade_damper="combined", sigma=0.4, m0=0.1, d=0.2)
    s = in_seconds(params)
    w = 2 * math.pi
    assert float(s.P_x) == pytest.approx(1.03 * w)
    assert float(s.n_b[0]) == pytest.approx(0.03067 * w)
    assert float(s.d[0]) == pytest.approx(0.2 * w)
    assert float(s.m0[0]) == pytest.approx(0.1 * w * w)
    assert float(s.sigma[0]) == 0.4 and float(s.m_hx) == 0.5  # hydraulic laws are per rad: unchanged


def test_linearized_removes_every_nonlinear_damper():
    params = tang_dowell_1986(geometry="exact", m_dx=0.1)
    lin = linearized(params)
    assert lin.blade_damper == "viscous" and lin.geometry == "linear"
    for name in ("sigma", "m_db", "m0", "d", "m_hx", "m_dx", "m_hz", "m_dz"):
        np.testing.assert_array_equal(getattr(lin, name), 0.0)
    assert float(lin.n_b[0]) == float(params.n_b[0])


def test_first_violation_is_vectorised_over_broadcast_grids():
    from gr_jax.parameters import first_violation, offending_values, violation_message

    eps1 = np.array([0.5, 0.9]).reshape(2, 1)
    eps2 = np.array([1.0, 1.5]).reshape(1, 2)
    values = {"eps1": eps1, "eps2": eps2, "P_x": np.array(1.03)}
    structure = dict(N=3, blade_damper="hydraulic", fuselage="roll")
    violation = first_violation(values, **structure)
    assert violation.label == "eps1*eps2" and violation.names == ("eps1", "eps2")
    np.testing.assert_array_equal(violation.mask, [[False, False], [False, True]])
    index, at = offending_values(violation, values)
    assert index == (1, 1) and at == {"eps1": 0.9, "eps2": 1.5}
    # The same condition and message as one rotor's validation.
    with pytest.raises(ValueError) as info:
        tang_dowell_1986(eps1=0.9, eps2=1.5)
    assert str(info.value) == violation_message(violation, at)
    assert first_violation({"eps1": eps1, "eps2": np.array([[1.0, 1.1]])}, **structure) is None
    negative = first_violation({"sigma": np.array([[0.4, 0.4, -0.1]]), "n_b": np.zeros((3, 1))}, **structure)
    assert negative.label == "sigma" and offending_values(negative, {"sigma": np.array([[0.4, 0.4, -0.1]])})[0] == (0, 2)
