"""Spectrum and line identification (gr_jax.analyses.spectrum) on signals with known lines."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.analyses import spectrum as sp

SPACING = 0.05  # s (20 Hz sampling)
N_SAMPLES = 4000  # 200 s
LAM, OMEGA = 1.03, 1.78


def _times():
    return jnp.arange(N_SAMPLES) * SPACING


def _fig7_signal(with_2omega=False):
    """lambda, Omega, 2 Omega - lambda, 2 Omega + lambda (and optionally 2 Omega), known amplitudes."""
    t = _times()
    lines = [(LAM, 1.3, 0.0), (OMEGA, 0.05, 0.4), (2 * OMEGA - LAM, 0.02, 1.0), (2 * OMEGA + LAM, 0.01, 2.0)]
    if with_2omega:
        lines.append((2 * OMEGA, 0.03, -1.0))
    return sum(a * jnp.cos(2 * math.pi * f * t + ph) for f, a, ph in lines), lines


def test_amplitude_spectrum_gives_the_sine_amplitude():
    t = _times()
    f, a = sp.amplitude_spectrum(SPACING, 2.0 * jnp.sin(2 * math.pi * 1.234 * t) + 0.7)
    k = int(jnp.argmax(a))
    assert float(f[k]) == pytest.approx(1.234, abs=1.0 / (4 * N_SAMPLES * SPACING))
    assert float(a[k]) == pytest.approx(2.0, rel=0.01)
    assert float(f[-1]) == pytest.approx(0.5 / SPACING)  # Nyquist


def test_fig7_lines_identified_with_amplitudes():
    x, _ = _fig7_signal()
    r = sp.response_lines(SPACING, x, OMEGA)
    assert float(r.lam) == pytest.approx(LAM, abs=1e-4)
    np.testing.assert_allclose(r.line_frequency, [LAM, OMEGA, 2 * OMEGA - LAM, 2 * OMEGA, 2 * OMEGA + LAM], atol=1e-4)
    # Present: all but 2 Omega, which is absent from the signal.
    assert r.present.tolist() == [True, True, True, False, True]
    expected = {0: 1.3, 1: 0.05, 2: 0.02, 4: 0.01}
    for i, amp in expected.items():
        assert float(r.peak_frequency[i]) == pytest.approx(float(r.line_frequency[i]), abs=2e-3)
        assert float(r.peak_amplitude[i]) == pytest.approx(amp, rel=0.02)
    # A pure line spectrum: only the taper's leakage lies outside the line bands.
    assert float(r.broadband_fraction) < 1e-3


def test_all_five_lines_and_the_tolerance():
    x, _ = _fig7_signal(with_2omega=True)
    r = sp.response_lines(SPACING, x, OMEGA)
    assert bool(jnp.all(r.present))
    assert float(r.peak_amplitude[3]) == pytest.approx(0.03, rel=0.02)
    # Told that Omega is 0.1 Hz off, the narrow default tolerance (3 / T = 0.015 Hz) finds
    # nothing at the 2 Omega-type lines; lambda is still found.
    off = sp.response_lines(SPACING, x, OMEGA + 0.1)
    assert off.present.tolist() == [True, False, False, False, False]


def test_broadband_fraction_detects_a_continuous_spectrum():
    x, _ = _fig7_signal()
    key = jax.random.PRNGKey(0)
    noise = jax.random.normal(key, x.shape)
    # Low-pass the noise to the band 0-5 Hz so that it sits between the lines, as in Fig. 7.
    f = jnp.fft.rfftfreq(N_SAMPLES, SPACING)
    noise = jnp.fft.irfft(jnp.fft.rfft(noise) * (f < 5.0), n=N_SAMPLES)
    noise = 0.3 * noise / jnp.std(noise)  # noise power 0.09 against line power ~0.85
    clean = sp.response_lines(SPACING, x, OMEGA)
    noisy = sp.response_lines(SPACING, x + noise, OMEGA)
    frac = float(noisy.broadband_fraction)
    # Expected: noise power outside the bands / total, about 0.09 / 0.94 x (1 - band coverage).
    assert 0.05 < frac < 0.12
    assert frac > 100 * float(clean.broadband_fraction)
    assert bool(noisy.present[0]) and float(noisy.lam) == pytest.approx(LAM, abs=1e-3)


def test_response_lines_vmaps():
    x, _ = _fig7_signal()
    y = 0.5 * x
    batched = jax.vmap(lambda s, w: sp.response_lines(SPACING, s, w))(jnp.stack([x, y]), jnp.array([OMEGA, OMEGA]))
    for i, s in enumerate((x, y)):
        single = sp.response_lines(SPACING, s, OMEGA)
        np.testing.assert_allclose(batched.peak_amplitude[i], single.peak_amplitude, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(batched.broadband_fraction[i], single.broadband_fraction, rtol=1e-9, atol=1e-15)


def test_combination_frequencies():
    f = sp.combination_frequencies(1.0, 10.0, order=1)
    assert sorted(set(np.round(np.asarray(f), 9).tolist())) == [0.0, 1.0, 9.0, 10.0, 11.0]
