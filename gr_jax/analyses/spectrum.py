"""Amplitude spectrum of a steady response and the combination lines of the paper's Fig. 7.

``amplitude_spectrum`` is a Hann-tapered, zero-padded FFT scaled so that a sinusoid of
amplitude A shows a peak of height A (the taper's coherent gain divided out).

``identify_lines`` looks, for each expected line (by default the paper's Fig. 7 set
lambda, Omega, 2 Omega - lambda, 2 Omega, 2 Omega + lambda), for the largest local maximum of
the amplitude spectrum within ``tolerance`` [Hz] of it, and calls the line present when that
peak is above ``threshold`` x the largest peak of the spectrum.

``broadband_fraction`` is the second chaos indicator: the fraction of the spectral power (mean
removed, DC excluded) that lies outside narrow bands around every combination frequency
|m lambda + n Omega| with |m|, |n| <= ``order``. A periodic or quasi-periodic (2-torus: the
whirl at lambda and the rotor at Omega) response has all its power on that lattice, so the
fraction is small (leakage of the taper only, ~1e-4 or less for records of many periods); a
chaotic response has a continuous spectrum and a fraction of order 0.1 or more. The bands have a
half-width of ``halfwidth_bins`` resolution bins 1 / T (the Hann main lobe is +/- 2 bins).

``response_lines`` does all of this for a sampled roll history (jitted; Python numbers among its
arguments are static). Pure jnp: jit- and vmap-able.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .time_integration import power_spectrum_peak

TWO_PI = 2.0 * math.pi

#: The lines of the paper's Fig. 7, in the order of ``fig7_lines``.
FIG7_LINE_NAMES = ("lambda", "Omega", "2 Omega - lambda", "2 Omega", "2 Omega + lambda")


def fig7_lines(lam, Omega):
    """Frequencies [Hz] of the paper's Fig. 7 lines for whirl lam and rotor speed Omega [Hz],
    shape (5,), order of FIG7_LINE_NAMES."""
    lam = jnp.asarray(lam, dtype=jnp.result_type(float))
    Omega = jnp.asarray(Omega, dtype=lam.dtype)
    return jnp.stack([lam, Omega, 2.0 * Omega - lam, 2.0 * Omega, 2.0 * Omega + lam])


def _hann(n: int):
    return 0.5 - 0.5 * jnp.cos(TWO_PI * jnp.arange(n) / (n - 1))


def amplitude_spectrum(spacing, signal, pad: int = 4):
    """Single-sided amplitude spectrum of a uniformly sampled signal.

    spacing: sample spacing [s]; signal: (n,). Mean removed, Hann taper, zero-padded to pad n.
    Returns (frequencies [Hz], amplitude [signal units]) of length pad n // 2 + 1; a sinusoid
    A cos(2 pi f t) appears as a peak of height A at f (to within the scalloping of the
    padded grid, < 1 % for pad >= 4).
    """
    x = signal - jnp.mean(signal)
    n = x.shape[-1]
    w = _hann(n)
    spec = jnp.fft.rfft(x * w, n=pad * n)
    amplitude = 2.0 * jnp.abs(spec) / jnp.sum(w)
    freqs = jnp.arange(spec.shape[-1]) / (pad * n * spacing)
    return freqs, amplitude


class LineReport(NamedTuple):
    """Spectral lines of a steady response (leading batch axes under vmap).

    lam: dominant frequency of the signal [Hz] (the whirl frequency lambda for theta_x).
    line_frequency: (L,) expected line frequencies [Hz] (Fig. 7 order: FIG7_LINE_NAMES).
    peak_frequency: (L,) frequency of the largest local maximum within tolerance [Hz].
    peak_amplitude: (L,) its amplitude [signal units]; 0 when there is no local maximum.
    present: (L,) peak_amplitude > threshold x the largest peak.
    broadband_fraction: fraction of the power outside the combination-line bands.
    total_power: sum of amplitude^2 over the padded bins, DC excluded (the fraction's denominator).
    """

    lam: jax.Array
    line_frequency: jax.Array
    peak_frequency: jax.Array
    peak_amplitude: jax.Array
    present: jax.Array
    broadband_fraction: jax.Array
    total_power: jax.Array


def identify_lines(freqs, amplitude, line_frequency, tolerance=0.02, threshold=1e-3):
    """For each expected line, the largest local maximum of ``amplitude`` within ``tolerance``.

    freqs, amplitude: from ``amplitude_spectrum``; line_frequency: (L,) [Hz]; tolerance [Hz];
    threshold: relative to the largest local maximum of the whole spectrum (DC excluded).
    Returns (peak_frequency (L,), peak_amplitude (L,), present (L,) bool). The peak frequency is
    refined by a parabola through the log amplitude of the three bins around it.
    """
    a = amplitude
    interior = jnp.zeros_like(a, dtype=bool).at[1:-1].set((a[1:-1] >= a[:-2]) & (a[1:-1] > a[2:]))
    biggest = jnp.max(jnp.where(interior, a, 0.0))
    df = freqs[1] - freqs[0]
    tiny = jnp.finfo(a.dtype).tiny

    def one(f_line):
        near = interior & (jnp.abs(freqs - f_line) <= tolerance)
        score = jnp.where(near, a, -1.0)
        k = jnp.argmax(score)
        found = score[k] > 0
        kc = jnp.clip(k, 1, a.shape[0] - 2)
        lm, l0, lp = jnp.log(a[kc - 1] + tiny), jnp.log(a[kc] + tiny), jnp.log(a[kc + 1] + tiny)
        denom = lm - 2.0 * l0 + lp
        delta = jnp.where(denom < 0, 0.5 * (lm - lp) / jnp.where(denom < 0, denom, -1.0), 0.0)
        f_peak = freqs[kc] + jnp.clip(delta, -0.5, 0.5) * df
        amp = jnp.where(found, a[k], 0.0)
        return jnp.where(found, f_peak, jnp.nan), amp, found & (amp > threshold * biggest)

    return jax.vmap(one)(jnp.asarray(line_frequency, dtype=a.dtype))


def combination_frequencies(lam, Omega, order: int = 6):
    """|m lambda + n Omega| for |m|, |n| <= order (with repeats), shape ((2 order + 1)^2,)."""
    m = jnp.arange(-order, order + 1)
    mm, nn = jnp.meshgrid(m, m, indexing="ij")
    return jnp.abs(mm.ravel() * lam + nn.ravel() * Omega)


def broadband_fraction(freqs, amplitude, lines, halfwidth):
    """Fraction of the power (DC bin excluded) farther than ``halfwidth`` [Hz] from every line.

    freqs, amplitude: from ``amplitude_spectrum``; lines: (L,) frequencies [Hz].
    Returns (fraction, total power) with power = amplitude^2 summed over the bins.
    """
    power = (amplitude**2).at[0].set(0.0)
    near = jnp.any(jnp.abs(freqs[:, None] - lines[None, :]) <= halfwidth, axis=1)
    total = jnp.sum(power)
    outside = jnp.sum(jnp.where(near, 0.0, power))
    return outside / jnp.where(total > 0, total, 1.0), total


@eqx.filter_jit
def response_lines(spacing, signal, Omega, *, lam=None, pad: int = 4, tolerance=None, threshold=1e-3,
                   order: int = 6, halfwidth_bins: float = 3.0) -> LineReport:
    """Fig. 7 lines and the broadband fraction of a steady roll response.

    Args:
        spacing: sample spacing [s]; signal: (n,) steady samples (e.g. theta_x after the
            transient); Omega: rotor speed [Hz].
        lam: whirl frequency [Hz]; None: the dominant peak of the signal.
        pad: zero padding factor. tolerance: line-matching tolerance [Hz] (None: 3 resolution
            bins, 3 / T). threshold: relative amplitude for ``present``.
        order: largest |m|, |n| of the combination lines m lambda + n Omega whose bands count
            as discrete. halfwidth_bins: half-width of each band in bins of 1 / T.
    Returns a ``LineReport``.
    """
    signal = jnp.asarray(signal, dtype=jnp.result_type(float))
    n = signal.shape[-1]
    record = n * spacing
    if lam is None:
        lam = power_spectrum_peak(spacing, signal[None], pad=pad)
    if tolerance is None:
        tolerance = 3.0 / record
    freqs, amp = amplitude_spectrum(spacing, signal, pad=pad)
    expected = fig7_lines(lam, Omega)
    f_peak, a_peak, present = identify_lines(freqs, amp, expected, tolerance, threshold)
    frac, total = broadband_fraction(freqs, amp, combination_frequencies(lam, Omega, order),
                                     halfwidth_bins / record)
    return LineReport(lam=jnp.asarray(lam), line_frequency=expected, peak_frequency=f_peak, peak_amplitude=a_peak,
                      present=present, broadband_fraction=frac, total_power=total)
