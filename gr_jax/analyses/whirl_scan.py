"""Every harmonic-balance limit cycle of a rotor at one speed, from a scalar equation in the whirl
frequency (docs/model.md section 5, "Every cycle by construction").

The single-harmonic balance is the equivalent-linearised rotor: each damper acts through its
describing function as a viscous damper whose coefficient depends on its own amplitude. Written in
complex amplitudes (xi = xi~c + i xi~s, zeta = theta_zc + i theta_zs, theta_x0 real), the equations
of ``models.harmonic_balance`` are

    (K + i D) xi + (1/2) eps1 lam^2 (theta_x0 - i zeta) = 0               blade (rows 1, 2)
    (X - i C_x) theta_x0 + eps2 lam^2 xi = 0                               roll (rows 3, 4)
    (Z - i C_z) zeta + i eps3 lam^2 xi = 0                                 pitch (rows 5, 6)

with P = Omega - lam, K = nu0^2 Omega^2 + omega_lag^2 - P^2, X = P_x^2 - lam^2, Z = P_z^2 - lam^2,
and the equivalent dampings D (blade, amplitude xi~0 = |xi|), C_x (roll, amplitude theta_x0) and
C_z (pitch). With a linear pitch gear, eliminating xi and zeta leaves one complex equation,

    (K_p + i D_p)(X - i C_x) = H,      H = (1/2) eps1 eps2 lam^4,
    K_p + i D_p = K + i D - G,         G = (1/2) eps1 eps3 lam^4 / (Z - i C_z)   (0 without pitch),

whose real and imaginary parts fix, at every lam, both equivalent dampings a cycle needs:

    X^2 + C_x^2 = H X / K_p,           D_p = H C_x / (X^2 + C_x^2).

What is left is one real equation in lam, of one of two kinds:

- nonlinear gear (m_hx > 0 or m_dx > 0): C_x = +sqrt(H X / K_p - X^2) (C_x >= 0: every coefficient
  is non-negative), the gear law gives theta_x0 in closed form (a quadratic, up to two roots), the
  roll equation gives xi~0 = theta_x0 sqrt(X^2 + C_x^2) / (eps2 lam^2), and the residual is
  ``D(xi~0) - D_required``: the blade law evaluated, never inverted;
- linear gear: C_x = 2 n_x lam is known and the residual is K_p (X^2 + C_x^2) - H X (times
  |Z - i C_z|^2 with pitch: a smooth function, no poles); at each of its roots the blade law is
  inverted for xi~0 (closed form for hydraulic, dry friction and both; a bracketed scan for the
  combined damper and for a force-velocity table, ``_table_velocities``), which fixes theta_x0.

The reduction needs every damper's equivalent damping to depend on its own rate amplitude only,
in the forms above: a blade ``elastomeric`` damper (its storage stiffness changes K with the lag
amplitude) and a tabulated gear (``gear_table``, not among the gear forms) are not covered, and
``harmonic_balance.limit_cycles`` gives such rotors to the seeded search.

Each residual is continuous in lam wherever its closed forms exist, and every cycle has X and K_p
of one sign: its whirl frequency lies between the roll frequency P_x and a zero of K_p (without
pitch the regressing lag frequency), and that interval is scanned (``search_intervals``) with
``n_scan`` points however narrow it is. ``scan_roots`` brackets every sign change, finds the ends
of the stretches where the residual exists (bisection of the existence test) and brackets a sign
change against them, and refines the most promising sampled minima of |residual| (golden section;
also between an edge and the scan point beyond it) to catch two roots closer than the scan (a
fold): then both are bracketed. Brackets are closed by the Illinois method. Every root is rebuilt
into the normalised unknowns, given two Newton steps on the full equations and checked on them
(``models.harmonic_balance.normalized_residual`` below ``atol``, 0 < lam < Omega) before it is
reported; its derivative is the implicit function theorem's (``harmonic_balance._implicit_root``).
What can still be missed is stated in docs/model.md: two roots in one scan interval without a
sampled minimum of |residual| between them, a stretch of existence shorter than the scan spacing
that contains no scan point, and more brackets of one kind than there are slots.

Everything here is for one rotor at one speed; ``harmonic_balance.limit_cycles`` batches it.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from ..models import harmonic_balance as hbm
from ..models.dampers import DRY_FRICTION_DF, HYDRAULIC_DF, combined_describing_function, combined_knee
from ..parameters import RotorParams, first_blade

#: The scan's first and last points, as fractions of the interval from its ends. An end where
#: K_p = 0 is a pole of the equivalent damping the cycle needs: the cycles next to it have the
#: largest amplitudes (theta_x0 ~ 1e3 rad 1e-6 of the interval away). 1e-12 keeps every cycle
#: below the reported bound of 1e8 rad inside the scan.
SCAN_MARGIN = 1e-12
#: Iterations of each refinement. Illinois converges superlinearly (order ~1.44) on a bracket:
#: from a scan interval to rounding takes about 10 steps, 24 leave a wide margin (and a root that
#: is not converged fails the check on the full equations, so it is never reported wrong).
#: Golden section shrinks its interval by 0.618 per step: 28 steps leave 1.4e-6 of the scan
#: interval, where the residual differs from its minimum by (1.4e-6)^2 of its curvature scale. The
#: existence edge is bisected to 2^-40 = 9e-13 of a scan interval: next to an edge where the
#: amplitude grows without bound (gear friction, a = (4/pi) m_dx / c as c -> 0) a cycle of 1e8 rad
#: lies within ~1e-11 m_dx/1e-3 of it.
ILLINOIS_STEPS = 24
GOLDEN_STEPS = 28
EDGE_STEPS = 40
#: Scan of the combined damper's equivalent damping beyond its knee, in log velocity.
COMBINED_SCAN = 32
COMBINED_SPAN = 1e6
#: Scan of a force-velocity table's N(W) / W (``_table_velocities``) in log W from its first
#: knot to TABLE_TAIL_SPAN times its last, TABLE_SCAN_PER_DECADE points a decade (at least
#: TABLE_SCAN_MIN). N(W) / W averages the slope M' over [0, W] with a smooth kernel in log W
#: (a knee in M spreads over about a factor 2-3 in W: the combined damper's peak past its knee
#: is 0.5 decade wide), so 12 a decade (a step of 1.21 in W) samples every feature at several
#: points, and a fold (two roots closer than that) is caught by the scan's minimum refinement.
#: Beyond TABLE_TAIL_SPAN times the last knot N(W) / W = d_K + (4/pi) c / W (1 + O(1e-6)) is
#: monotone in 1/W (d_K the end slope, c = M_K - d_K v_K): one more root at most, bracketed
#: against its limit d_K at W = infinity.
TABLE_SCAN_PER_DECADE = 12
TABLE_SCAN_MIN = 32
TABLE_TAIL_SPAN = 1e3
#: Roots of N(W) / W = level the scan keeps between the first knot and the tail. Every extremum
#: of N / W adds a root: a monotone N / W (a relief valve, falling past its knee; a hydraulic
#: law, rising) has one, a rise then a fall (the combined damper's shape) two; three leave room
#: for one more wiggle. Below the first knot (a cubic) the closed form has up to two and the
#: tail one more, so a table has up to 6 roots at one level.
TABLE_ROOTS = 3
_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


# --------------------------------------------------------------------------------------------
# The reduced equation


def _frame(params: RotorParams, Omega, lam):
    """The lam-dependent coefficients shared by both kinds of residual (see the module docstring)."""
    P = Omega - lam
    lam2 = lam * lam
    K = (first_blade(params.nu0) * Omega) ** 2 - P * P + first_blade(params.omega_lag)**2
    X = params.P_x**2 - lam2
    half_e1 = 0.5 * first_blade(params.eps1) * lam2
    H = half_e1 * params.eps2 * lam2
    if params.pitch:
        Z = params.P_z**2 - lam2
        C_z = 2.0 * params.n_z * lam
        Zc2 = Z * Z + C_z * C_z
        e3 = params.eps3 * lam2
        G_num_re = half_e1 * e3 * Z      # Re G = G_num_re / Zc2
        G_num_im = half_e1 * e3 * C_z    # Im G = G_num_im / Zc2
    else:
        Z = C_z = e3 = G_num_re = G_num_im = jnp.zeros_like(lam)
        Zc2 = jnp.ones_like(lam)
    return dict(P=P, lam2=lam2, K=K, X=X, H=H, Z=Z, C_z=C_z, Zc2=Zc2, e3=e3, G_re=G_num_re, G_im=G_num_im)


def _gear_amplitudes(params: RotorParams, lam, c):
    """Roll amplitudes theta_x0 > 0 at which the gear's nonlinear part adds c to C_x [Hz]:
    HDF m_hx lam^2 a^2 - c a + DF m_dx = 0. Returns ((small, large), (valid_small, valid_large))."""
    alpha = HYDRAULIC_DF * params.m_hx * lam * lam
    beta = DRY_FRICTION_DF * params.m_dx
    disc = c * c - 4.0 * alpha * beta
    root = jnp.sqrt(jnp.maximum(disc, 0.0))
    ok = (c > 0) & (disc >= 0)
    denominator = c + root
    safe_den = jnp.where(ok, denominator, 1.0)
    safe_alpha = jnp.where(alpha > 0, alpha, 1.0)
    small = 2.0 * beta / safe_den
    large = denominator / (2.0 * safe_alpha)
    return (small, large), (ok & (beta > 0), ok & (alpha > 0))


def _nonlinear_gear_state(params: RotorParams, Omega, lam):
    """C_x, D_required and the two candidate roll amplitudes at whirl frequency lam (nonlinear gear)."""
    f = _frame(params, Omega, lam)
    Kp_Zc2 = f["K"] * f["Zc2"] - f["G_re"]                 # K_p |Z - i C_z|^2
    safe = jnp.where(Kp_Zc2 != 0, Kp_Zc2, 1.0)
    N = f["H"] * f["X"] * f["Zc2"] / safe                   # X^2 + C_x^2 = H X / K_p
    C2 = N - f["X"] ** 2
    exists = (Kp_Zc2 != 0) & (N > 0) & (C2 >= 0)
    C = jnp.sqrt(jnp.maximum(C2, 0.0))
    D_required = f["H"] * C / jnp.where(exists, N, 1.0) + f["G_im"] / f["Zc2"]
    c = C - 2.0 * params.n_x * lam
    amplitudes, valid = _gear_amplitudes(params, lam, c)
    return f, C, N, D_required, exists, amplitudes, valid


def _blade_damping(params: RotorParams, xi0, P):
    """D(xi~0) = 2 n_b P + N_b(xi~0 P) / xi~0 [Hz^2 per unit lag] for P > 0. A force-velocity
    table's part comes from its sampled N(W) / W (``table_gain``): the scan's residual needs its
    signs and brackets, and every cycle is finished on the full equations with the exact law."""
    if params.blade_damper == "tabulated":
        W = 2.0 * math.pi * xi0 * jnp.abs(P)     # the lag-rate amplitude [rad/s]
        gain = table_gain(params.damper_table)(W)
        return 2.0 * first_blade(params.n_b) * P + first_blade(params.s_b) * gain * P / (2.0 * math.pi)
    return 2.0 * first_blade(params.n_b) * P + hbm.blade_equivalent_damping(params, xi0, P)


def nonlinear_gear_residual(params: RotorParams, Omega, lam, root: int):
    """The reduced equation with a nonlinear gear, on gear root ``root`` (0: smaller theta_x0).

    Returns (residual in [-1, 1], exists): (D(xi~0) - D_required) / (|D(xi~0)| + |D_required|),
    where the gear law fixes theta_x0 and the roll equation xi~0."""
    f, C, N, D_required, exists, amplitudes, valid = _nonlinear_gear_state(params, Omega, lam)
    a = amplitudes[root]
    ok = exists & valid[root] & (a > 0) & jnp.isfinite(a)
    xi0 = jnp.where(ok, a, 1.0) * jnp.sqrt(jnp.where(exists, N, 1.0)) / (params.eps2 * f["lam2"])
    D = _blade_damping(params, xi0, f["P"])
    scale = jnp.abs(D) + jnp.abs(D_required)
    value = (D - D_required) / jnp.where(scale > 0, scale, 1.0)
    ok = ok & jnp.isfinite(value)
    return jnp.where(ok, value, 0.0), ok


def linear_gear_residual(params: RotorParams, Omega, lam):
    """The reduced equation with a linear gear: K_p (X^2 + C_x^2) - H X (times |Z - i C_z|^2),
    divided by the sum of its terms' magnitudes (so in [-1, 1]); C_x = 2 n_x lam."""
    f = _frame(params, Omega, lam)
    C = 2.0 * params.n_x * lam
    R2 = f["X"] ** 2 + C * C
    a = (f["K"] * f["Zc2"]) * R2
    b = f["G_re"] * R2
    c = f["H"] * f["X"] * f["Zc2"]
    value = a - b - c
    scale = jnp.abs(a) + jnp.abs(b) + jnp.abs(c)
    ok = scale > 0
    return jnp.where(ok, value / jnp.where(ok, scale, 1.0), 0.0), ok


def search_intervals(params: RotorParams, Omega, n_scan: int, max_roots: int):
    """Whirl-frequency intervals (lo (I,), hi (I,)) that hold every cycle.

    A cycle needs X^2 + C_x^2 = H X / K_p > 0, so X and K_p have one sign: lam lies between a zero
    of X (lam = P_x) and one of K_p. Without pitch K_p = K, which grows with lam and is zero at the
    regressing lag frequency Omega - sqrt(nu0^2 Omega^2 + omega_lag^2): one interval, between that
    frequency and P_x (however close the two are: near the Coleman critical speed they nearly
    coincide, and the scan then resolves the narrow interval as finely as a wide one). With pitch
    the zeros of K_p |Z - i C_z|^2 (smooth) are found by ``scan_roots`` on (0, Omega), and the
    intervals are those between consecutive zeros of X and K_p where X K_p > 0 (empty intervals,
    lo = hi = 0, pad the fixed count)."""
    zero = jnp.zeros_like(Omega)
    if not params.pitch:
        regressing = Omega - jnp.sqrt((first_blade(params.nu0) * Omega) ** 2 + first_blade(params.omega_lag)**2)
        lo = jnp.clip(jnp.minimum(regressing, params.P_x), zero, Omega)
        hi = jnp.clip(jnp.maximum(regressing, params.P_x), zero, Omega)
        return lo[None], hi[None]

    def stiffness(lam):
        f = _frame(params, Omega, lam)
        value = f["K"] * f["Zc2"] - f["G_re"]
        scale = jnp.abs(f["K"] * f["Zc2"]) + jnp.abs(f["G_re"])
        return value / jnp.where(scale > 0, scale, 1.0), scale > 0

    zeros, found = scan_roots(stiffness, zero, Omega, n_scan, max_roots)
    points = jnp.concatenate([jnp.stack([zero, jnp.clip(params.P_x, zero, Omega), Omega]),
                              jnp.where(found, zeros, Omega)])
    points = jnp.sort(points)
    lo, hi = points[:-1], points[1:]
    # X and K_p change sign only at these points, so X K_p > 0 holds on every other interval:
    # those (at most half, rounded up) are scanned.
    middle = 0.5 * (lo + hi)
    f = _frame(params, Omega, middle)
    same_sign = f["X"] * (f["K"] * f["Zc2"] - f["G_re"]) > 0
    keep, real = _first(same_sign & (hi > lo), (len(lo) + 1) // 2)
    return jnp.where(real, lo[keep], zero), jnp.where(real, hi[keep], zero)


# --------------------------------------------------------------------------------------------
# From a root to the normalised unknowns


def _normalized_unknowns(params: RotorParams, f, lam, C, log_a):
    """y = (u, w, [z_c, z_s,] log theta_x0, lam) from the roll equation (and the pitch equation)."""
    u = -f["X"] / (params.eps2 * f["lam2"])
    w = C / (params.eps2 * f["lam2"])
    if params.pitch:
        z_c = f["e3"] * (u * f["C_z"] + w * f["Z"]) / f["Zc2"]
        z_s = -f["e3"] * (u * f["Z"] - w * f["C_z"]) / f["Zc2"]
        return jnp.stack([u, w, z_c, z_s, log_a, lam], axis=-1)
    return jnp.stack([u, w, log_a, lam], axis=-1)


def nonlinear_gear_cycle(params: RotorParams, Omega, lam, root: int):
    """Normalised unknowns of the cycle at a root lam of ``nonlinear_gear_residual``; and validity."""
    f, C, N, D_required, exists, amplitudes, valid = _nonlinear_gear_state(params, Omega, lam)
    a = amplitudes[root]
    ok = exists & valid[root] & (a > 0) & jnp.isfinite(a)
    return _normalized_unknowns(params, f, lam, C, jnp.log(jnp.where(ok, a, 1.0))), ok


def _gear_forms(params: RotorParams, gear_terms):
    """(gear linear, use the larger root) per rotor, for the gear terms that may be present."""
    gear_linear = (params.m_hx == 0) & (params.m_dx == 0)
    if "m_hx" not in gear_terms:
        return gear_linear, jnp.zeros((), bool)
    if "m_dx" not in gear_terms:
        return gear_linear, jnp.ones((), bool)
    return gear_linear, params.m_hx > 0


def primary_residual(params: RotorParams, Omega, lam, gear_terms=("m_hx", "m_dx")):
    """The reduced equation that holds every cycle of a rotor but the second gear root: the
    linear-gear residual when the gear is linear, else the nonlinear-gear residual on the larger
    gear root (the only one without gear friction) or, with friction alone, the smaller.
    gear_terms: those of m_hx, m_dx that may be non-zero (static: the others' forms are skipped)."""
    gear_linear, large = _gear_forms(params, gear_terms)
    value, ok = linear_gear_residual(params, Omega, lam)
    if gear_terms:
        forms = [nonlinear_gear_residual(params, Omega, lam, r) for r in (0, 1) if ("m_dx", "m_hx")[r] in gear_terms]
        nonlinear, ok_nonlinear = forms[0] if len(forms) == 1 else tuple(
            jnp.where(large, b, a) for a, b in zip(forms[0], forms[1]))
        value = jnp.where(gear_linear, value, nonlinear)
        ok = jnp.where(gear_linear, ok, ok_nonlinear)
    return value, ok


def primary_cycles(params: RotorParams, Omega, lam, gear_terms=("m_hx", "m_dx")):
    """Normalised unknowns (k, n) and validity (k,) of the cycles at a root of ``primary_residual``
    (k: the blade law's velocity roots, ``_blade_velocities``)."""
    gear_linear, large = _gear_forms(params, gear_terms)
    y, ok = linear_gear_cycles(params, Omega, lam)
    if gear_terms:
        forms = [nonlinear_gear_cycle(params, Omega, lam, r) for r in (0, 1) if ("m_dx", "m_hx")[r] in gear_terms]
        y_nl, ok_nl = forms[0] if len(forms) == 1 else tuple(jnp.where(large, b, a) for a, b in zip(forms[0], forms[1]))
        k = ok.shape[0]
        y = jnp.where(gear_linear, y, jnp.broadcast_to(y_nl, (k,) + y_nl.shape))
        ok = jnp.where(gear_linear, ok, jnp.zeros((k,), bool).at[0].set(ok_nl))
    return y, ok


def secondary_residual(params: RotorParams, Omega, lam):
    """The nonlinear-gear residual on the smaller gear root, which exists only with both a
    hydraulic and a dry-friction part in the gear (m_hx > 0 and m_dx > 0)."""
    value, ok = nonlinear_gear_residual(params, Omega, lam, 0)
    return value, ok & (params.m_hx > 0) & (params.m_dx > 0)


def _blade_velocities(params: RotorParams, t):
    """Lag-rate amplitudes V > 0 with N_b(V) / V = t (the blade's equivalent damping beyond 2 n_b).

    Returns (V (k,), valid (k,)), k = 2: closed forms for hydraulic, dry friction and both (a
    quadratic); k = 3 for the combined damper: the quadratic part below the knee in closed form and
    up to two roots beyond it from a bracketed log scan (N_b(V) / V rises past the knee, then falls
    towards d: it can cross a level twice there)."""
    sigma, m_db, m0, d = (getattr(params, n)[..., 0] for n in ("sigma", "m_db", "m0", "d"))
    kind = params.blade_damper
    zero = jnp.zeros_like(t)
    none = jnp.zeros((2,), dtype=bool)
    if kind == "viscous":
        return jnp.stack([zero, zero]), none
    if kind in ("hydraulic", "dry_friction", "hydraulic_dry"):
        alpha = HYDRAULIC_DF * sigma if kind != "dry_friction" else zero
        beta = DRY_FRICTION_DF * m_db if kind != "hydraulic" else zero
        disc = t * t - 4.0 * alpha * beta
        root = jnp.sqrt(jnp.maximum(disc, 0.0))
        ok = (t > 0) & (disc >= 0)
        den = jnp.where(ok, t + root, 1.0)
        small = 2.0 * beta / den
        large = den / (2.0 * jnp.where(alpha > 0, alpha, 1.0))
        return jnp.stack([small, large]), jnp.stack([ok & (beta > 0), ok & (alpha > 0)])
    if kind == "combined":
        knee = combined_knee(sigma, m0)
        inner = t / (HYDRAULIC_DF * jnp.where(sigma > 0, sigma, 1.0))
        inner_ok = (t > 0) & (inner <= knee)

        def g(log_v):
            V = jnp.exp(log_v)
            value = combined_describing_function(V, sigma, m0, d) / V - t
            return value, jnp.isfinite(value)

        # From half the knee: a peak of N_b(V) / V just past the knee is then between scan points.
        lo = jnp.log(knee) - math.log(2.0)
        roots, found = scan_roots(g, lo, lo + math.log(2.0 * COMBINED_SPAN), COMBINED_SCAN, 2, margin=0.0)
        outer = jnp.exp(roots)
        return jnp.concatenate([inner[None], outer]), jnp.concatenate([inner_ok[None], found & (outer > knee)])
    if kind == "tabulated":
        return _table_velocities(params.damper_table, first_blade(params.s_b), t)
    if kind == "elastomeric":
        raise ValueError("blade_damper: the whirl-frequency scan does not cover the elastomeric damper (its storage "
                         "stiffness depends on the lag amplitude); harmonic balance uses the seeded search for it")
    raise ValueError(f"blade_damper: unknown damper type {kind!r}")


def _table_velocities(table, s_b, t):
    """Lag-rate amplitudes V > 0 [Hz] with s_b N(V) / V = t of a force-velocity table
    (``models.damper_tables.ForceVelocityTable``, seconds units: solved for W = 2 pi V at the
    level tau = 2 pi t / s_b [1/s]).

    Three parts that together cover (0, infinity):
    - below the first knot v_1 the law is the cubic M = d_0 v + c_2 v|v| + c_3 v^3, whose
      N(W) / W = d_0 + (8 / 3 pi) c_2 W + (3/4) c_3 W^2 is a quadratic: up to two roots, closed form;
    - from v_1 to TABLE_TAIL_SPAN v_K a log scan (``scan_roots``, TABLE_ROOTS roots);
    - beyond, where N(W) / W = d_K + c / W to 1e-6, one root in closed form.
    Returns (V (2 + TABLE_ROOTS + 1,), valid)."""
    ends = _table_pieces(table)
    h = table.velocity[1]
    positive = s_b > 0
    tau = 2.0 * math.pi * t / jnp.where(positive, s_b, 1.0)

    # Below the first knot: the Hermite cubic on [0, v_1] (M(0) = 0) in closed form.
    alpha, beta = HYDRAULIC_DF * ends["c2"], 0.75 * ends["c3"]
    gamma = ends["d0"] - tau
    disc = alpha * alpha - 4.0 * beta * gamma
    q = -0.5 * (alpha + (1.0 if alpha >= 0 else -1.0) * jnp.sqrt(jnp.maximum(disc, 0.0)))
    safe_q = jnp.where(q != 0, q, 1.0)
    small = jnp.stack([q / beta if beta != 0 else jnp.full_like(q, jnp.inf), gamma / safe_q])
    small_ok = (disc >= 0) & (q != 0) & jnp.isfinite(small) & (small > 0) & (small <= h)

    # The scan from the first knot well past the last (the law's linear extension), on N(W) / W
    # sampled once per table (the table is static) and interpolated linearly in log W: roots to
    # ~1e-4, which is all the whirl-frequency scan needs (signs and brackets); every cycle it
    # reports is rebuilt and given Newton steps on the full equations with the exact describing
    # function, and checked there (module docstring), so the sampling error does not reach it.
    lo, hi = _table_grid(table)
    n_scan = max(TABLE_SCAN_MIN, math.ceil(TABLE_SCAN_PER_DECADE * (hi - lo) / math.log(10.0)))
    gain = table_gain(table)

    def g(log_w):
        value = gain(jnp.exp(log_w)) - tau
        return value, jnp.isfinite(value)

    roots, found = scan_roots(g, jnp.full_like(tau, lo), jnp.full_like(tau, hi), n_scan, TABLE_ROOTS, margin=0.0)
    middle = jnp.exp(roots)

    # The tail: beyond W_tail, N(W) / W = d_K + (4 / pi) c / W to 1e-6 (c = M_K - d_K v_K): its
    # root in closed form.
    W_tail = math.exp(hi)
    excess = tau - ends["d_end"]
    far = ends["c_tail"] / jnp.where(excess != 0, excess, 1.0)
    far_ok = (excess != 0) & (far > W_tail)
    far = jnp.where(far_ok, far, 2.0 * W_tail)

    W = jnp.concatenate([small, middle, far[None]])
    ok = jnp.concatenate([small_ok, found, far_ok[None]]) & positive & (t > 0) & jnp.isfinite(W) & (W > 0)
    return W / (2.0 * math.pi), ok


#: Points a decade of the sampled N(W) / W that the table scan interpolates (``table_gain``).
TABLE_GAIN_PER_DECADE = 64


def _table_grid(table):
    """(lo, hi) of the table scan in log W [rad/s]: the first knot to TABLE_TAIL_SPAN x the last."""
    return math.log(table.velocity[1]), math.log(table.velocity[-1] * TABLE_TAIL_SPAN)


def _table_pieces(table):
    """The closed forms at both ends of a table's N(W) / W: below the first knot the Hermite cubic
    M = d0 v + c2 v|v| + c3 v^3 gives d0 + (8 / 3 pi) c2 W + (3/4) c3 W^2; beyond TABLE_TAIL_SPAN x
    the last knot the linear extension gives d_K + (4 / pi) c / W to 1e-6 (c = M_K - d_K v_K)."""
    pieces = table.piece_polynomials()
    _, d0, c2, c3 = pieces[0]
    m_end, d_end = pieces[-1][:2]
    return dict(d0=d0, c2=c2, c3=c3, d_end=d_end, c_tail=(4.0 / math.pi) * (m_end - d_end * table.velocity[-1]))


def table_gain(table):
    """W -> N(W) / W [1/s] of a force-velocity table (seconds units, W [rad/s] >= 0, any shape),
    for the scan: exact below the first knot, beyond the tail's start to 1e-6, and between them
    interpolated linearly in log W on 64 points a decade sampled once per table at trace time (the
    table is static), relative error (h^2 / 8) |d^2 (N / W) / d(log W)^2| / (N / W), below 2e-4
    for knees the scan resolves."""
    lo, hi = _table_grid(table)
    n = max(8, math.ceil(TABLE_GAIN_PER_DECADE * (hi - lo) / math.log(10.0)))
    log_grid = np.linspace(lo, hi, n)
    with jax.ensure_compile_time_eval():
        samples = jnp.exp(jnp.asarray(log_grid))
        sampled = np.asarray(table.describing_function(samples) / samples)
    ends = _table_pieces(table)
    grid, values = jnp.asarray(log_grid), jnp.asarray(sampled)

    def gain(W):
        W = jnp.asarray(W)
        safe = jnp.where(W > 0, W, 1.0)
        below = ends["d0"] + HYDRAULIC_DF * ends["c2"] * W + 0.75 * ends["c3"] * W * W
        beyond = ends["d_end"] + ends["c_tail"] / safe
        middle = jnp.interp(jnp.log(safe), grid, values)
        return jnp.where(W <= math.exp(lo), below, jnp.where(W >= math.exp(hi), beyond, middle))

    return gain


def linear_gear_cycles(params: RotorParams, Omega, lam):
    """Normalised unknowns of the (up to two) cycles at a root lam of ``linear_gear_residual``."""
    f = _frame(params, Omega, lam)
    C = 2.0 * params.n_x * lam
    R2 = f["X"] ** 2 + C * C
    D_required = f["H"] * C / R2 + f["G_im"] / f["Zc2"]
    P = f["P"]
    t = (D_required - 2.0 * first_blade(params.n_b) * P) / P
    V, ok = _blade_velocities(params, t)
    xi0 = V / P
    a = xi0 * params.eps2 * f["lam2"] / jnp.sqrt(R2)
    ok = ok & (a > 0) & jnp.isfinite(a)
    y = jax.vmap(lambda la: _normalized_unknowns(params, f, lam, C, la))(jnp.log(jnp.where(ok, a, 1.0)))
    return y, ok


# --------------------------------------------------------------------------------------------
# Roots of a scalar function on an interval


def _illinois(fn, lo, hi, f_lo, f_hi):
    """Close a bracket [lo, hi] with f_lo f_hi < 0 (Illinois: regula falsi that halves the value
    kept at an end that stays; Dowell & Jarratt 1971). Returns the last iterate."""

    def step(_, state):
        a, b, fa, fb = state
        x = (a * fb - b * fa) / (fb - fa)
        x = jnp.where(jnp.isfinite(x) & (x > jnp.minimum(a, b)) & (x < jnp.maximum(a, b)), x, 0.5 * (a + b))
        fx, _ = fn(x)
        same = jnp.sign(fx) == jnp.sign(fb)
        # [a, x] when fx has fb's sign (a stays: halve its value), else [b, x].
        return jnp.where(same, a, b), x, jnp.where(same, 0.5 * fa, fb), fx

    _, b, _, _ = jax.lax.fori_loop(0, ILLINOIS_STEPS, step, (lo, hi, f_lo, f_hi))
    return b


def _edge(fn, inside, outside):
    """The last point where fn exists between ``inside`` (exists) and ``outside`` (does not)."""

    def step(_, ends):
        a, b = ends
        m = 0.5 * (a + b)
        _, ok = fn(m)
        return jnp.where(ok, m, a), jnp.where(ok, b, m)

    a, _ = jax.lax.fori_loop(0, EDGE_STEPS, step, (inside, outside))
    return a


def _golden_minimum(fn, lo, hi, sign):
    """Where sign * fn is least on [lo, hi] (golden section; a point where fn does not exist counts
    as +inf). Returns (x, sign * fn(x))."""

    def value(x):
        v, ok = fn(x)
        return jnp.where(ok, sign * v, jnp.inf)

    c = hi - _INV_PHI * (hi - lo)
    d = lo + _INV_PHI * (hi - lo)

    def step(_, s):
        a, b, c, d, fc, fd = s
        left = fc < fd
        a2 = jnp.where(left, a, c)
        b2 = jnp.where(left, d, b)
        c2 = jnp.where(left, b2 - _INV_PHI * (b2 - a2), d)
        d2 = jnp.where(left, c, a2 + _INV_PHI * (b2 - a2))
        new = value(jnp.where(left, c2, d2))
        fc2 = jnp.where(left, new, fd)
        fd2 = jnp.where(left, fc, new)
        return a2, b2, c2, d2, fc2, fd2

    a, b, c, d, fc, fd = jax.lax.fori_loop(0, GOLDEN_STEPS, step, (lo, hi, c, d, value(c), value(d)))
    x = jnp.where(fc < fd, c, d)
    return x, jnp.minimum(fc, fd)


def _first(mask, size):
    """Indices of the first ``size`` True entries of a 1-D mask, and which of them are real
    (one argmax per entry: cheaper under vmap than a sized nonzero)."""
    rank = jnp.cumsum(mask)
    index = jnp.stack([jnp.argmax(mask & (rank == k + 1)) for k in range(size)] or [jnp.zeros((), jnp.int32)])[:size]
    return index, jnp.arange(size) < rank[-1]


def _least(score, size):
    """Indices of the ``size`` least finite entries of a 1-D score (repeated argmin), and which are real."""
    index, real = [], []
    for _ in range(size):
        i = jnp.argmin(score)
        index.append(i)
        real.append(jnp.isfinite(score[i]))
        score = score.at[i].set(jnp.inf)
    return jnp.stack(index), jnp.stack(real)


def scan_roots(fn, lo, hi, n_scan: int, max_roots: int, *, margin: float = SCAN_MARGIN,
               max_edges: int = 4, max_minima: int = 3):
    """Every root of a scalar function on (lo, hi), up to ``max_roots`` of them.

    fn(x) -> (value, exists) elementwise. Sign changes between scan points where fn exists are
    bracketed; where existence changes between two scan points (the first ``max_edges`` such
    places), the edge is located and a sign change against it bracketed; a sampled local minimum
    of |fn| between neighbours of one sign (the ``max_minima`` whose parabola through the three
    samples dips lowest) is refined by golden section
    and, when the minimum crosses zero, both roots around it are bracketed. The first
    ``max_roots`` brackets (sign changes first, then edges, then minima) are closed. Returns
    (roots (max_roots,), found (max_roots,)), in no particular order.
    """
    x = lo + (hi - lo) * jnp.linspace(margin, 1.0 - margin, n_scan)
    v, ok = fn(x)
    s = jnp.sign(v)

    # Sign changes between neighbours where fn exists.
    change = ok[:-1] & ok[1:] & (s[:-1] * s[1:] < 0)
    i, real = _first(change, max_roots)
    b_lo, b_hi, f_lo, f_hi, b_ok = [x[i]], [x[i + 1]], [v[i]], [v[i + 1]], [real]

    # Existence edges: the edge point, then a sign change between it and its scan neighbour.
    edge = ok[:-1] != ok[1:]
    j, real = _first(edge, max_edges)
    inside = jnp.where(ok[j], x[j], x[j + 1])
    outside = jnp.where(ok[j], x[j + 1], x[j])
    e = jax.vmap(lambda a, b: _edge(fn, a, b))(inside, outside)
    v_e, ok_e = fn(e)
    v_in = jnp.where(ok[j], v[j], v[j + 1])
    b_lo.append(jnp.minimum(inside, e))
    b_hi.append(jnp.maximum(inside, e))
    f_lo.append(jnp.where(inside < e, v_in, v_e))
    f_hi.append(jnp.where(inside < e, v_e, v_in))
    real_edge = real
    b_ok.append(real & ok_e & (jnp.sign(v_e) * jnp.sign(v_in) < 0))

    # Sampled local minima of |fn| between neighbours of one sign (two close roots: a fold), as
    # triples (left, middle, right): the scan's own, and at each edge (edge, inside, the next scan
    # point beyond it): two roots between an edge and the scan point next to it have no scan
    # point between them.
    beyond = jnp.clip(jnp.where(ok[j], j - 1, j + 2), 0, n_scan - 1)
    t_left = jnp.concatenate([x[:-2], e])
    t_mid = jnp.concatenate([x[1:-1], inside])
    t_right = jnp.concatenate([x[2:], x[beyond]])
    v_left = jnp.concatenate([v[:-2], v_e])
    v_mid = jnp.concatenate([v[1:-1], v_in])
    v_right = jnp.concatenate([v[2:], v[beyond]])
    edge_triple = real_edge & ok_e & ok[beyond] & (beyond != jnp.where(ok[j], j, j + 1))
    t_ok = jnp.concatenate([ok[1:-1] & ok[:-2] & ok[2:], edge_triple])
    sm = jnp.sign(v_mid)
    t_ok = t_ok & (sm == jnp.sign(v_left)) & (sm == jnp.sign(v_right)) & (sm != 0)
    a0, a1, a2 = jnp.abs(v_left), jnp.abs(v_mid), jnp.abs(v_right)
    # The scan's triples: a minimum in the middle. At an edge the minimum may lie anywhere between
    # the edge and the scan point beyond (the edge's value is where the bisection stopped).
    interior = jnp.arange(t_ok.shape[0]) < n_scan - 2
    t_ok = t_ok & (~interior | ((a1 <= a0) & (a1 <= a2)))
    # The most promising first: least minimum of the parabola through the three values.
    curvature = a2 - 2.0 * a1 + a0
    predicted = a1 - (a2 - a0) ** 2 / (8.0 * jnp.where(curvature > 0, curvature, jnp.inf))
    k, real = _least(jnp.where(t_ok, predicted, jnp.inf), max_minima)
    left = jnp.minimum(t_left[k], t_right[k])
    right = jnp.maximum(t_left[k], t_right[k])
    f_left = jnp.where(t_left[k] < t_right[k], v_left[k], v_right[k])
    f_right = jnp.where(t_left[k] < t_right[k], v_right[k], v_left[k])
    sign = sm[k]
    m, low = jax.vmap(lambda a, b, sg: _golden_minimum(fn, a, b, sg))(left, right, sign)
    crossed = real & (low < 0)
    v_m = -sign * jnp.abs(low)
    b_lo += [left, m]
    b_hi += [m, right]
    f_lo += [f_left, v_m]
    f_hi += [v_m, f_right]
    b_ok += [crossed, crossed]

    b_lo, b_hi, f_lo, f_hi, b_ok = (jnp.concatenate(a) for a in (b_lo, b_hi, f_lo, f_hi, b_ok))
    # Close only the first max_roots brackets along x.
    order, real = _first(b_ok, max_roots)
    b_lo, b_hi, f_lo, f_hi = (a[order] for a in (b_lo, b_hi, f_lo, f_hi))
    b_ok = real
    roots = jax.vmap(lambda a, b, fa, fb: _illinois(fn, a, b, fa, fb))(b_lo, b_hi, f_lo, f_hi)
    _, ok_root = fn(roots)
    return roots, b_ok & ok_root
