"""The batching convention (gr_jax.batching): every public analysis takes a RotorParams with
leading batch dimensions, broadcast against those of its other arguments, and returns what a
Python loop of single calls returns; a shape that does not broadcast is a ValueError naming the
argument.

Tolerances. A batch is one ``jax.vmap`` of the single-point function, so it runs the same
operations on the same numbers; XLA may still evaluate a batched operation (a batched LAPACK
eigen-decomposition, a vectorised reduction) in another order and round the last bit
differently. For the direct results (eigenvalues, band edges, Floquet rates) that is ~1e-15
relative (RTOL_DIRECT = 1e-12 leaves room). A root found by Newton or a continuation starts from
seeds with such differences and ends within its own tolerance of the same root (1e-10 here;
RTOL_ITERATED = 1e-8). Adaptive time integration amplifies a last-bit difference through the
step-size control: RTOL_INTEGRATED = 1e-6, as tests/test_time_integration.py uses for vmap.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gr_jax as g
from gr_jax import batching
from gr_jax.analyses import continuation as cont
from gr_jax.analyses import floquet, harmonic_balance as hb, linear, thresholds as th, time_integration as ti
from gr_jax.analyses import lyapunov as lyap
from gr_jax.parameters import tang_dowell_1986

RTOL_DIRECT = 1e-12
RTOL_ITERATED = 1e-8
RTOL_INTEGRATED = 1e-6

N_B = (0.03067, 0.05, 0.02)
OMEGA = (1.5, 1.78, 2.2)


@pytest.fixture(scope="module")
def base():
    return tang_dowell_1986()


@pytest.fixture(scope="module")
def rotors(base):
    """Three rotors differing in n_b, as one batched RotorParams, and each on its own."""
    batch = g.batch_rotor(base, n_b=jnp.asarray(N_B))
    return batch, [base.replace(n_b=v) for v in N_B]


def _assert_tree_close(batched, singles, rtol, atol=0.0):
    """Every leaf of ``batched`` (leading axis: the batch) equals the stacked single results."""
    leaves_b, tree_b = jax.tree_util.tree_flatten(batched)
    stacked = jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *singles)
    leaves_s, tree_s = jax.tree_util.tree_flatten(stacked)
    assert tree_b == tree_s
    for b, s in zip(leaves_b, leaves_s):
        b, s = np.asarray(b), np.asarray(s)
        assert b.shape == s.shape
        if b.dtype.kind in "fc":
            np.testing.assert_allclose(b, s, rtol=rtol, atol=atol, equal_nan=True)
        else:
            np.testing.assert_array_equal(b, s)


# --------------------------------------------------------------------------------------------
# The helpers


def test_batch_rotor_broadcasts_values_to_every_leaf(base):
    batch = g.batch_rotor(base, n_b=jnp.array([[0.02], [0.03]]), sigma=jnp.array([0.2, 0.4, 0.6]))
    assert batch.n_b.shape == (2, 3, base.N) and batch.nu0.shape == (2, 3, base.N)  # per blade
    assert batch.P_x.shape == (2, 3) and batch.sigma.shape == (2, 3, base.N)
    np.testing.assert_array_equal(batch.sigma[1, 2], [0.6] * base.N)  # a blade coefficient on every blade
    assert batching.batch_shape(batch) == (2, 3)


def test_batch_rotor_errors_name_the_parameter(base):
    with pytest.raises(ValueError, match="^sigma: batch shape"):
        g.batch_rotor(base, n_b=jnp.array([0.02, 0.03]), sigma=jnp.array([0.2, 0.4, 0.6]))
    with pytest.raises(ValueError, match="^omega: not a model parameter"):
        g.batch_rotor(base, omega=jnp.array([1.0, 2.0]))
    with pytest.raises(ValueError, match="^n_b: must be >= 0"):
        g.batch_rotor(base, n_b=jnp.array([0.02, -0.03]))


def test_batch_shape_names_the_argument(rotors):
    batch, _ = rotors
    assert batching.batch_shape(batch, Omega=jnp.zeros((4, 1))) == (4, 3)
    with pytest.raises(ValueError, match="^Omega: batch shape \\(2,\\)"):
        batching.batch_shape(batch, Omega=jnp.zeros(2))


def test_map_batch_runs_the_point_function_directly_without_a_batch(base):
    seen = []

    def point(p, w):
        seen.append(jnp.shape(w))
        return w * p.n_b[0]

    assert float(batching.map_batch(point, base, jnp.asarray(2.0))) == pytest.approx(2.0 * float(base.n_b[0]))
    assert seen == [()]


# --------------------------------------------------------------------------------------------
# Every public analysis: a batch equals a loop


def test_linear_analyses(rotors):
    batch, singles = rotors
    W = jnp.asarray(OMEGA)
    _assert_tree_close(linear.linear_stability(batch, W),
                       [linear.linear_stability(p, w) for p, w in zip(singles, OMEGA)], RTOL_DIRECT, 1e-15)
    _assert_tree_close(linear.growth_rate(batch, W), [linear.growth_rate(p, w) for p, w in zip(singles, OMEGA)],
                       RTOL_DIRECT, 1e-15)
    _assert_tree_close(linear.multiblade_eigenvalues(batch, W),
                       [linear.multiblade_eigenvalues(p, w) for p, w in zip(singles, OMEGA)], RTOL_DIRECT, 1e-15)
    _assert_tree_close(linear.critical_mode(batch, W), [linear.critical_mode(p, w) for p, w in zip(singles, OMEGA)],
                       RTOL_DIRECT, 1e-15)
    # The rotor batch broadcasts against a grid of speeds.
    grid = linear.growth_rate(batch, jnp.asarray(OMEGA)[:, None])
    assert grid.shape == (3, 3)
    np.testing.assert_allclose(grid[0, 2], linear.growth_rate(singles[2], OMEGA[0]), rtol=RTOL_DIRECT)


def test_unstable_bands(rotors):
    batch, singles = rotors
    _assert_tree_close(linear.unstable_bands(batch, 0.5, 4.0, options=linear.BandsOptions(num=41)),
                       [linear.unstable_bands(p, 0.5, 4.0, options=linear.BandsOptions(num=41)) for p in singles], RTOL_DIRECT, 1e-15)


def test_floquet(rotors):
    batch, singles = rotors
    W = jnp.asarray(OMEGA)
    _assert_tree_close(floquet.floquet_analysis(batch, W),
                       [floquet.floquet_analysis(p, w) for p, w in zip(singles, OMEGA)], RTOL_DIRECT, 1e-12)
    np.testing.assert_allclose(floquet.floquet_growth_rate(batch, W),
                               [floquet.floquet_growth_rate(p, w) for p, w in zip(singles, OMEGA)], rtol=RTOL_DIRECT)
    assert floquet.floquet_growth_rates(batch, W).shape == (3, 8)


def _without_iterations(result):
    """The result with its Newton iteration counts zeroed: of several seeds that reach the same
    root, rounding may keep another one (the roots agree to RTOL_ITERATED, their counts need not)."""
    where = (lambda r: r.branches.iterations) if isinstance(result, hb.LimitCycles) else (lambda r: r.iterations)
    return eqx.tree_at(where, result, jnp.zeros_like(where(result)))


def test_harmonic_balance(rotors):
    batch, singles = rotors
    W = jnp.asarray(OMEGA)
    _assert_tree_close(_without_iterations(hb.limit_cycles(batch, W)),
                       [_without_iterations(hb.limit_cycles(p, w)) for p, w in zip(singles, OMEGA)], RTOL_ITERATED, 1e-12)
    _assert_tree_close(hb.solve_limit_cycle(batch, W),
                       [hb.solve_limit_cycle(p, w) for p, w in zip(singles, OMEGA)], RTOL_ITERATED, 1e-12)
    _assert_tree_close(_without_iterations(hb.hb_onset(batch)),
                       [_without_iterations(hb.hb_onset(p)) for p in singles], RTOL_ITERATED, 1e-12)


def test_simulate_and_simulate_history(rotors):
    batch, singles = rotors
    W = jnp.asarray(OMEGA)
    options = ti.IntegrationOptions(t_end=8.0, window=4.0, n_samples=64)
    x0 = jnp.asarray([0.1, 0.2, 0.05])
    # The adaptive controller may take another step here and there in a batch (see the module
    # docstring): the step counts are left out, the states agree to RTOL_INTEGRATED.
    steps = lambda r: r._replace(num_steps=None)  # noqa: E731
    _assert_tree_close(steps(ti.simulate(batch, W, x0, options=options)),
                       [steps(ti.simulate(p, w, a, options=options)) for p, w, a in zip(singles, OMEGA, x0)],
                       RTOL_INTEGRATED, 1e-12)
    ts = jnp.linspace(0.0, 4.0, 17)
    _assert_tree_close(steps(ti.simulate_history(batch, W, ts, x0, options=options)),
                       [steps(ti.simulate_history(p, w, ts, a, options=options)) for p, w, a in zip(singles, OMEGA, x0)],
                       RTOL_INTEGRATED, 1e-9)


def test_largest_lyapunov(rotors):
    batch, singles = rotors
    W = jnp.asarray(OMEGA)
    options = lyap.LyapunovOptions(t_transient=2.0, t_record=4.0, n_blocks=4, save_samples=True)
    x0 = jnp.asarray([0.1, 0.2, 0.05])
    # Constant-step RK4: the batch runs the single trajectory's operations; a last-bit
    # difference of a vectorised norm grows at most with the (here negative or small) exponent
    # over 6 s, far below RTOL_ITERATED.
    _assert_tree_close(lyap.largest_lyapunov(batch, W, x0, options=options),
                       [lyap.largest_lyapunov(p, w, a, options=options) for p, w, a in zip(singles, OMEGA, x0)],
                       RTOL_ITERATED, 1e-12)
    with pytest.raises(ValueError, match="^theta_x0: batch shape \\(2,\\)"):
        lyap.largest_lyapunov(batch, 1.78, jnp.asarray([0.1, 0.2]), options=options)
    with pytest.raises(ValueError, match="^v0: expected vectors of shape"):
        lyap.largest_lyapunov(batch, 1.78, 0.1, v0=jnp.ones(3), options=options)


@pytest.mark.slow
def test_limit_cycle_branch(rotors):
    batch, singles = rotors
    options = cont.ContinuationOptions(max_points=64)
    _assert_tree_close(cont.limit_cycle_branch(batch, "Omega", interval=(0.5, 4.0), options=options),
                       [cont.limit_cycle_branch(p, "Omega", interval=(0.5, 4.0), options=options) for p in singles],
                       RTOL_ITERATED, 1e-10)


@pytest.mark.slow
def test_thresholds():
    base = tang_dowell_1986(blade_damper="dry_friction", m_db=0.025, m_hx=0.5)
    m_db = (0.025, 0.03)
    batch = g.batch_rotor(base, m_db=jnp.asarray(m_db))
    singles = [base.replace(m_db=v) for v in m_db]
    W = (1.78, 2.0)
    _assert_tree_close(th.hb_threshold(batch, jnp.asarray(W)), [th.hb_threshold(p, w) for p, w in zip(singles, W)],
                       RTOL_ITERATED, 1e-12)
    options = th.ThresholdOptions(n_bisect=3, integration=ti.IntegrationOptions(
        t_end=30.0, window=10.0, sign_smoothing=0.01, bound=4.0, n_samples=64))
    _assert_tree_close(th.disturbance_threshold(batch, jnp.asarray(W), options=options),
                       [th.disturbance_threshold(p, w, options=options) for p, w in zip(singles, W)],
                       RTOL_INTEGRATED, 1e-9)


# --------------------------------------------------------------------------------------------
# Shapes that do not broadcast


def test_mismatched_shapes_name_the_argument(rotors):
    batch, _ = rotors
    two = jnp.asarray([1.5, 1.78])
    for call in (lambda: linear.linear_stability(batch, two), lambda: linear.growth_rate(batch, two),
                 lambda: floquet.floquet_analysis(batch, two), lambda: hb.limit_cycles(batch, two),
                 lambda: hb.solve_limit_cycle(batch, two)):
        with pytest.raises(ValueError, match="^Omega: batch shape \\(2,\\) does not broadcast"):
            call()
    with pytest.raises(ValueError, match="^Omega_min: batch shape \\(2,\\)"):
        linear.unstable_bands(batch, jnp.asarray([0.5, 0.6]), 4.0)
    options = ti.IntegrationOptions(t_end=8.0, window=4.0, n_samples=64)
    with pytest.raises(ValueError, match="^theta_x0: batch shape \\(2,\\)"):
        ti.simulate(batch, 1.78, two, options=options)
    with pytest.raises(ValueError, match="^y0: batch shape \\(2,\\)"):
        ti.simulate_history(batch, 1.78, jnp.linspace(0.0, 1.0, 5), y0=jnp.zeros((2, 8)), options=options)
