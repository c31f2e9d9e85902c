"""One compiled function per sweep: a chunk of grid points in, every requested result out.

The kernel is ``jax.jit(jax.vmap(point))`` where ``point`` builds the rotor of one grid point
from the base parameters and the axis values, and runs the requested analyses on it. Only the
spec's structure is static, so one compilation serves every chunk (the last one padded).

On a host with several JAX devices (GPUs, or CPU devices made with
``XLA_FLAGS=--xla_force_host_platform_device_count=N``) the chunks are dealt out to the devices
in turn: each device runs its own copy of the kernel on whole chunks (inputs placed there with
``jax.device_put``; ``ChunkKernel.dispatch`` returns before the chunk is done, so GPUs all work at
once). Every chunk is computed by the same program on the same padded values as in a
single-device run, so the file is the same to the last bit. CPU devices take turns
(``concurrent_chunks``): on a CPU they exercise the multi-device path rather than speed it up.
(Splitting each chunk instead would change the batch width, and XLA's vectorised reductions then
round a few results differently in the last bit. One SPMD program partitioned over the devices,
``jit`` with a ``NamedSharding``, hung on the CPU runtime for harmonic-balance chunks of 256
points and more, every thread idle, likely a collective in the vmapped Newton loops; and
``shard_map`` is refused by lineax's solves.)

Compilation is paid once: kernels are kept in this process, keyed on the model structure, the
analyses with their settings and the axis names (the base parameters are an argument, so sweeps
that differ only in parameter values share one), and XLA's executables are kept on disk by JAX's
persistent compilation cache, so a second ``gr-jax run`` of a config skips compilation. The cache
folder is ``$GR_JAX_CACHE_DIR``, by default ``gr_jax/xla`` under the user's cache folder
(``$XDG_CACHE_HOME`` or ``~/.cache``); ``GR_JAX_CACHE_DIR=off`` turns it off, and a cache folder
the user gave JAX (``jax_compilation_cache_dir``) is left as it is.
"""

from __future__ import annotations

import dataclasses
import json
import os
from types import SimpleNamespace
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..analyses.harmonic_balance import SEARCH_COEFFICIENTS, HBOptions, limit_cycles
from ..analyses.linear import linear_growth, linear_modes, linear_stability, mode_names
from ..analyses.lyapunov import LyapunovOptions, largest_lyapunov
from ..analyses.spectrum import FIG7_LINE_NAMES, response_lines
from ..analyses.time_integration import simulate, simulate_history
from ..parameters import BLADE_COEFFICIENTS, PARAMETER_NAMES, blade_target, with_values
from ..results import FLOQUET, INTEGRATION, LYAPUNOV
from ..storage import ResultField, flag_attrs
from . import regimes
from .spec import (
    LYAPUNOV_DEFAULTS,
    SweepSpec,
    gear_friction,
    integration_options,
    lyapunov_friction,
    nonzero_coefficients,
    ode_friction,
)

DEFAULT_MAX_BRANCHES = 4

#: hb/status of a sweep whose blades may differ: harmonic balance ran, or does not apply.
HB_APPLIES, HB_NOT_APPLICABLE = 0, 1
HB_STATUS_FLAGS = ((HB_APPLIES, "ok"), (HB_NOT_APPLICABLE, "not_applicable"))
#: What the file and the log say where harmonic balance does not apply.
HB_NOT_APPLICABLE_MESSAGE = ("harmonic balance assumes identical blades (one lag amplitude for all, the multiblade "
                             "reduction): it is not applicable where the blades differ; those points have "
                             "hb/status = not_applicable and no limit cycles (linear stability by Floquet analysis "
                             "and time integration cover them)")

#: Environment variable: the persistent compilation cache folder ("off": none).
CACHE_DIR_ENV = "GR_JAX_CACHE_DIR"


def compilation_cache_dir() -> str | None:
    """The persistent compilation cache folder for sweeps (None: off)."""
    setting = os.environ.get(CACHE_DIR_ENV)
    if setting is not None:
        setting = setting.strip()
        return None if setting.lower() in ("", "0", "off", "none", "false") else os.path.expanduser(setting)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "gr_jax", "xla")


def enable_compilation_cache() -> str | None:
    """Turn on JAX's persistent compilation cache in ``compilation_cache_dir()`` (unless the user
    configured one); every compilation is kept, however short. Returns the folder in use."""
    if jax.config.jax_compilation_cache_dir:
        return jax.config.jax_compilation_cache_dir
    folder = compilation_cache_dir()
    if folder is None:
        return None
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder


def Field(path, dtype, extra_dims, units, description, fill, flags=()) -> ResultField:
    """A result dataset: its HDF5 path, dtype, trailing dimensions, units, meaning and fill."""
    attrs = flag_attrs({name: code for code, name in flags}) if flags else {}
    return ResultField(path=path, dtype=np.dtype(dtype), extra_dims=tuple(extra_dims), units=units,
                       description=description, fill=fill, attrs=attrs)


def result_fields(spec: SweepSpec) -> list[Field]:
    """Every dataset the sweep writes, in the order of the HDF5 layout."""
    if spec.reduced is not None:
        return reduced_fields(spec)
    N = spec.structure["N"]
    pitch = spec.structure["fuselage"] == "roll_pitch"
    fields: list[Field] = []
    if "linear" in spec.analyses and spec.linear_method == "floquet":
        fields += [
            Field("linear/growth_rate", "f8", (), "Hz",
                  "largest Floquet growth rate log|mu| / (2 pi T) of the rotating-frame equations (amplitude ~ "
                  "exp(2 pi g t))", np.nan),
            Field("linear/stable", "u1", (), "1", "1 where every Floquet multiplier is inside the unit circle", 255),
            Field("linear/critical_frequency", "f8", (), "Hz",
                  "fixed-frame frequency of the least-stable Floquet mode's roll motion", np.nan),
            Field("linear/status", "i1", (), "1", "outcome of the monodromy integration", -1, tuple(FLOQUET)),
        ]
    elif "linear" in spec.analyses:
        fields += [
            Field("linear/growth_rate", "f8", (), "Hz",
                  "largest real part of the multiblade eigenvalues (amplitude ~ exp(2 pi g t))", np.nan),
            Field("linear/stable", "u1", (), "1", "1 where every multiblade eigenvalue has a negative real part", 255),
            Field("linear/critical_frequency", "f8", (), "Hz",
                  "frequency of the least-stable coupled multiblade mode", np.nan),
        ]
    if spec.analyses.get("linear", {}).get("modes"):
        # Every mode (linear_modes), named in the attribute "modes" (space separated, mode order).
        names = mode_names(spec.base_params)
        mode = (("mode", len(names)),)
        fields += [dataclasses.replace(f, attrs={"modes": " ".join(names)}) for f in (
            Field("linear/frequency", "f8", mode, "Hz",
                  "fixed-frame frequency of every multiblade mode (attribute modes: their names)", np.nan),
            Field("linear/damping_ratio", "f8", mode, "%",
                  "damping ratio -Re s / |s| of every multiblade mode, in percent (< 0: unstable)", np.nan),
            Field("linear/uncoupled_frequency", "f8", mode, "Hz",
                  "undamped uncoupled line of every mode (eps1 = 0): |Omega - omega_rot|, Omega + omega_rot, "
                  "P_x, (P_z,) then omega_rot", np.nan),
        )]
    if "hb" in spec.analyses:
        branch = (("branch", spec.analyses["hb"].get("max_branches", DEFAULT_MAX_BRANCHES)),)
        fields += [
            Field("hb/theta_x0", "f8", branch, "rad", "harmonic-balance roll amplitude of each limit cycle (NaN: none)", np.nan),
            Field("hb/xi0", "f8", branch, "rad", "scaled lag amplitude xi~0 = kappa xi0 of each limit cycle", np.nan),
            Field("hb/lam", "f8", branch, "Hz", "fuselage whirl frequency lambda of each limit cycle", np.nan),
            Field("hb/converged", "u1", branch, "1", "1 where Newton converged to a non-trivial root", 255),
            Field("hb/n_branches", "i2", (), "1", "number of distinct limit cycles found", -1),
        ]
        if pitch:
            fields.append(Field("hb/theta_z0", "f8", branch, "rad", "harmonic-balance pitch amplitude", np.nan))
        if spec.dissimilar_blades:
            fields.append(Field("hb/status", "i1", (), "1", "whether harmonic balance applies at the point: "
                                "not_applicable where the blades differ (it assumes identical blades; the other hb "
                                "results are then empty)", -1, HB_STATUS_FLAGS))
    if "ode" in spec.analyses:
        blade = (("blade", N),)
        fields += [
            Field("ode/theta_x_amp", "f8", (), "rad", "max |theta_x| over the final window", np.nan),
            Field("ode/xi_amp", "f8", blade, "rad", "max |xi~_k| (scaled lag) over the final window, per blade", np.nan),
            Field("ode/xi_amp_deg", "f8", blade, "deg", "physical lag amplitude xi~_k / kappa, per blade", np.nan),
            Field("ode/lam", "f8", (), "Hz", "dominant fuselage frequency over the final window", np.nan),
            Field("ode/inter_blade_phase", "f8", blade, "rad", "phase of blade k+1 minus blade k", np.nan),
            Field("ode/growth_ratio", "f8", (), "1", "amplitude of the window's second half over its first half", np.nan),
            Field("ode/status", "i1", (), "1", "outcome of the time integration", -1,
                  tuple(INTEGRATION)),
        ]
        if pitch:
            fields.append(Field("ode/theta_z_amp", "f8", (), "rad", "max |theta_z| over the final window", np.nan))
        if "history" in spec.analyses["ode"]:
            time = (("time", spec.analyses["ode"]["history"]),)
            fields += [
                Field("ode/history/theta_x", "f8", time, "rad", "roll angle theta_x(t) at the times ode/history/t", np.nan),
                Field("ode/history/xi", "f8", time + blade, "rad", "scaled lag angles xi~_k(t) = kappa xi_k(t)", np.nan),
            ]
            if pitch:
                fields.append(Field("ode/history/theta_z", "f8", time, "rad", "pitch angle theta_z(t)", np.nan))
    if "lyapunov" in spec.analyses:
        line = (("line", len(FIG7_LINE_NAMES)),)
        fields += [
            Field("lyapunov/exponent", "f8", (), "1/s",
                  "largest Lyapunov exponent from the tangent equations (> 0: chaos; 0: torus; < 0: locked)", np.nan),
            Field("lyapunov/stderr", "f8", (), "1/s", "standard error of the mean of the block exponents", np.nan),
            Field("lyapunov/broadband_fraction", "f8", (), "1",
                  "fraction of the roll spectral power away from every line |m lambda + n Omega|", np.nan),
            Field("lyapunov/lam", "f8", (), "Hz", "dominant roll frequency of the record", np.nan),
            Field("lyapunov/lines_present", "u1", line, "1",
                  "Fig. 7 lines found in the roll spectrum: " + ", ".join(FIG7_LINE_NAMES), 255),
            Field("lyapunov/max_angle", "f8", (), "rad", "largest |angle| (scaled lag or fuselage) over the record", np.nan),
            Field("lyapunov/status", "i1", (), "1", "outcome of the tangent integration", -1,
                  tuple(LYAPUNOV)),
        ]
    fields += physical_fields(spec)
    fields.append(Field("map/regime", "i1", (), "1", regimes.DESCRIPTION, -1, regimes.FLAGS))
    return fields


# --------------------------------------------------------------------------------------------
# reduce: Omega, the worst case over the rotor speed range at each point of the other axes

#: Severity of a regime, lowest first: the worst regime over a speed range is the most severe
#: of those at the speeds (``failed`` never comes from linear and harmonic balance alone).
REGIME_SEVERITY = (regimes.STABLE, regimes.LIMIT_CYCLE, regimes.DISTURBANCE_DEPENDENT, regimes.UNBOUNDED,
                   regimes.FAILED)
REDUCED_REGIME_DESCRIPTION = (
    "worst regime over the rotor speed range (reduce: Omega), the most severe of those at the scan speeds and at "
    "the worst linear speed, in the order stable, limit_cycle, disturbance_dependent, unbounded: "
    + ", ".join(f"{i} {n}" for i, n in regimes.FLAGS) + " (-1: not computed); rules in gr_jax.sweep.regimes")


def reduced_fields(spec: SweepSpec) -> list[Field]:
    """The datasets of a sweep reduced over Omega (``reduce: Omega``): the worst case over the
    speed range at every point of the remaining axes (docs/model.md, the worst case over Omega)."""
    pitch = spec.structure["fuselage"] == "roll_pitch"
    fields: list[Field] = []
    if "linear" in spec.analyses:
        fields += [
            Field("linear/growth_rate", "f8", (), "Hz",
                  "worst (largest) multiblade growth rate over the rotor speed range, refined between the scan speeds",
                  np.nan),
            Field("linear/stable", "u1", (), "1", "1 where the rotor is linearly stable at every speed of the range",
                  255),
            Field("linear/critical_frequency", "f8", (), "Hz",
                  "frequency of the least-stable coupled multiblade mode at the worst speed linear/worst_Omega",
                  np.nan),
            Field("linear/worst_Omega", "f8", (), "Hz", "rotor speed where the worst growth rate occurs", np.nan),
            Field("linear/scan_growth_rate", "f8", (), "Hz",
                  "largest growth rate at the scan speeds alone (no refinement), for comparison", np.nan),
        ]
    if "hb" in spec.analyses:
        what = [("theta_x0", "rad", "roll amplitude theta_x0"), ("xi0", "rad", "scaled lag amplitude xi~0 = kappa xi0")]
        if pitch:
            what.append(("theta_z0", "rad", "pitch amplitude theta_z0"))
        for name, units, text in what:
            fields += [
                Field(f"hb/{name}", "f8", (), units,
                      f"largest harmonic-balance {text} over the rotor speed range (NaN: no limit cycle)", np.nan),
                Field(f"hb/{name}_Omega", "f8", (), "Hz", f"rotor speed where hb/{name} occurs", np.nan),
            ]
        fields += [
            Field("hb/lag_deg", "f8", (), "deg",
                  "largest physical lag amplitude xi~0 / kappa over the range (at hb/xi0_Omega)", np.nan),
            Field("hb/n_cycle_speeds", "i2", (), "1", "scan speeds at which harmonic balance finds a limit cycle", -1),
            Field("hb/cycle_Omega_min", "f8", (), "Hz", "lowest scan speed with a limit cycle (NaN: none)", np.nan),
            Field("hb/cycle_Omega_max", "f8", (), "Hz", "highest scan speed with a limit cycle (NaN: none)", np.nan),
            Field("hb/n_branches", "i2", (), "1", "most distinct limit cycles at one scan speed", -1),
        ]
    structure = _physical_structure(spec)
    if structure is not None:
        form = structure[1]
        if "linear" in spec.analyses:
            fields += [
                Field("physical/linear/growth_rate", "f8", (), "1/s",
                      "worst growth rate of the amplitude over the range, 2 pi linear/growth_rate", np.nan),
                Field("physical/linear/critical_frequency", "f8", (), "rad/s",
                      "frequency of the least-stable mode at the worst speed, 2 pi linear/critical_frequency", np.nan),
                Field("physical/linear/worst_Omega", "f8", (), "rad/s", "the worst speed, 2 pi linear/worst_Omega",
                      np.nan),
            ]
        if "hb" in spec.analyses:
            fields.append(Field("physical/hb/lag_amplitude", "f8", (), "deg",
                                "largest physical lag amplitude xi~0 / kappa over the range", np.nan))
            if form == "rotation":
                fuselage = [("roll_amplitude", "deg", "roll amplitude")] + (
                    [("pitch_amplitude", "deg", "pitch amplitude")] if pitch else [])
            else:
                fuselage = [("hub_displacement_x", "m", "hub displacement amplitude in x")] + (
                    [("hub_displacement_y", "m", "hub displacement amplitude in y")] if pitch else [])
            fields += [Field(f"physical/hb/{name}", "f8", (), units, f"largest harmonic-balance {text} over the range",
                             np.nan) for name, units, text in fuselage]
    fields.append(Field("map/regime", "i1", (), "1", REDUCED_REGIME_DESCRIPTION, -1, regimes.FLAGS))
    return fields


def _worst_regime(codes):
    """The most severe of regime codes (last axis), by REGIME_SEVERITY."""
    rank = np.zeros(max(REGIME_SEVERITY) + 1, np.int32)
    rank[list(REGIME_SEVERITY)] = np.arange(len(REGIME_SEVERITY))
    order = jnp.asarray(REGIME_SEVERITY, jnp.int32)
    return order[jnp.max(jnp.asarray(rank)[codes], axis=-1)]


def _reduced_point_function(spec: SweepSpec) -> Callable:
    """point(base parameters, {axis name: value}) -> {dataset path: value} of a reduced sweep."""
    from ..analyses.linear import _growth_rate_core
    from ..analyses.worst_case import _worst, default_candidates, golden_steps, scan_speeds, worst_limit_cycle_point

    analyses = spec.analyses
    param_axes = [a.name for a in spec.axes if blade_target(a.name)[0] in PARAMETER_NAMES]
    speeds = scan_speeds(spec.reduced.values)
    steps = golden_steps(speeds, 1e-6)
    hb = dict(analyses.get("hb", {}))
    hb.setdefault("max_branches", DEFAULT_MAX_BRANCHES)
    hb_options = _hb_options(spec, hb) if "hb" in analyses else None
    physical = _physical_structure(spec)

    def point(base, values: dict[str, jax.Array]) -> dict[str, jax.Array]:
        params = with_values(base, {name: values[name] for name in param_axes}) if param_axes else base
        out: dict[str, jax.Array] = {}
        worst = None
        if "linear" in analyses:
            worst = _worst(params, jnp.asarray(speeds), steps, default_candidates(params))
            at = linear_stability(params, worst.Omega)
            out["linear/growth_rate"] = worst.growth_rate
            out["linear/stable"] = (worst.growth_rate < 0).astype(jnp.uint8)
            out["linear/critical_frequency"] = at.critical_frequency
            out["linear/worst_Omega"] = worst.Omega
            out["linear/scan_growth_rate"] = worst.scan_growth_rate
        codes = None
        if "hb" in analyses:
            cyc = worst_limit_cycle_point(params, speeds, hb_options)
            scan = cyc.scan
            if worst is not None:
                # The worst linear speed too: a band narrower than the scan spacing has its cycles looked for.
                worst_speed = jnp.where(jnp.isnan(worst.Omega), speeds[0], worst.Omega)
                extra = limit_cycles(params, worst_speed, options=hb_options)
                n_per_speed = jnp.concatenate([scan.n_branches, extra.n_branches[None]])
                amp = lambda name: jnp.nanmax(getattr(extra.branches, name), initial=-jnp.inf)  # noqa: E731
                ex = {name: jnp.where(extra.n_branches > 0, amp(name), -jnp.inf)
                      for name in ("theta_x0", "xi0", "theta_z0")}
                pairs = {"theta_x0": (cyc.theta_x0, cyc.theta_x0_Omega), "xi0": (cyc.xi0, cyc.xi0_Omega),
                         "theta_z0": (cyc.theta_z0, cyc.theta_z0_Omega)}
                merged = {}
                for name, (v, w) in pairs.items():
                    v0 = jnp.where(jnp.isnan(v), -jnp.inf, v)
                    better = ex[name] > v0
                    merged[name] = (jnp.where(better, ex[name], v), jnp.where(better, worst_speed, w))
                cyc = cyc._replace(theta_x0=merged["theta_x0"][0], theta_x0_Omega=merged["theta_x0"][1],
                                   xi0=merged["xi0"][0], xi0_Omega=merged["xi0"][1])
                if params.pitch:
                    cyc = cyc._replace(theta_z0=merged["theta_z0"][0], theta_z0_Omega=merged["theta_z0"][1])
                g = jnp.concatenate([jax.vmap(lambda w: _growth_rate_core(params, w))(jnp.asarray(speeds)),
                                     worst.growth_rate[None]])
                linear_at = SimpleNamespace(stable=g < 0)
            else:
                n_per_speed = scan.n_branches
                linear_at = None
            # The regime at each scan speed (and the worst linear one) from what classify reads.
            codes = regimes.classify(linear_at, SimpleNamespace(n_branches=n_per_speed), None)
            out["hb/theta_x0"] = cyc.theta_x0
            out["hb/theta_x0_Omega"] = cyc.theta_x0_Omega
            out["hb/xi0"] = cyc.xi0
            out["hb/xi0_Omega"] = cyc.xi0_Omega
            if params.pitch:
                out["hb/theta_z0"] = cyc.theta_z0
                out["hb/theta_z0_Omega"] = cyc.theta_z0_Omega
            out["hb/lag_deg"] = jnp.degrees(cyc.xi0 / params.kappa[0])
            out["hb/n_cycle_speeds"] = cyc.n_cycle_speeds.astype(jnp.int16)
            out["hb/cycle_Omega_min"] = cyc.cycle_Omega_min
            out["hb/cycle_Omega_max"] = cyc.cycle_Omega_max
            out["hb/n_branches"] = jnp.max(n_per_speed).astype(jnp.int16)
        if codes is None and worst is not None:
            codes = jnp.where(worst.growth_rate < 0, regimes.STABLE, regimes.UNBOUNDED)[None]
            codes = jnp.where(jnp.isnan(worst.growth_rate), regimes.FAILED, codes)
        if physical is not None:
            two_pi = 2.0 * jnp.pi
            if worst is not None:
                out["physical/linear/growth_rate"] = two_pi * out["linear/growth_rate"]
                out["physical/linear/critical_frequency"] = two_pi * out["linear/critical_frequency"]
                out["physical/linear/worst_Omega"] = two_pi * out["linear/worst_Omega"]
            if "hb" in analyses:
                rotation = physical[1] == "rotation"
                fuselage = jnp.degrees if rotation else (lambda theta: theta)
                names = (("roll_amplitude", "pitch_amplitude") if rotation
                         else ("hub_displacement_x", "hub_displacement_y"))
                out["physical/hb/lag_amplitude"] = out["hb/lag_deg"]
                out[f"physical/hb/{names[0]}"] = fuselage(out["hb/theta_x0"])
                if params.pitch:
                    out[f"physical/hb/{names[1]}"] = fuselage(out["hb/theta_z0"])
        out["map/regime"] = (_worst_regime(jnp.atleast_1d(codes)) if codes is not None
                             else jnp.asarray(-1)).astype(jnp.int8)
        return out

    return point


# --------------------------------------------------------------------------------------------
# physical: the results in SI units when the model was given in SI units (model.physical)


def _physical_structure(spec: SweepSpec) -> tuple[float | list[float], str] | None:
    """(blade inertia I_b [kg m^2]: one number, or a list of N where the blades' differ; fuselage
    form) of a sweep with model.physical, else None."""
    if not spec.physical:
        return None
    from ..physical import fuselage_form, physical_scale

    return physical_scale(spec.physical)["blade_inertia"], fuselage_form(spec.physical)


def physical_fields(spec: SweepSpec) -> list[Field]:
    """The /physical datasets of a sweep whose model is given in SI units (none otherwise):
    the point analyses' results in physical units (docs/model.md section 11)."""
    structure = _physical_structure(spec)
    if structure is None:
        return []
    _, form = structure
    N = spec.structure["N"]
    pitch = spec.structure["fuselage"] == "roll_pitch"
    if form == "rotation":
        fuselage = [("roll_amplitude", "deg", "fuselage roll amplitude")]
        if pitch:
            fuselage.append(("pitch_amplitude", "deg", "fuselage pitch amplitude"))
    else:
        fuselage = [("hub_displacement_x", "m", "hub displacement amplitude in x (the roll direction)")]
        if pitch:
            fuselage.append(("hub_displacement_y", "m", "hub displacement amplitude in y (the pitch direction)"))
    fields: list[Field] = []
    if "linear" in spec.analyses:
        fields += [
            Field("physical/linear/critical_frequency", "f8", (), "rad/s",
                  "frequency of the least-stable coupled multiblade mode, 2 pi linear/critical_frequency", np.nan),
            Field("physical/linear/growth_rate", "f8", (), "1/s",
                  "growth rate of the amplitude, exp(g t) with t in s: 2 pi linear/growth_rate", np.nan),
        ]
        if spec.analyses["linear"].get("modes"):
            names = mode_names(spec.base_params)
            fields.append(dataclasses.replace(
                Field("physical/linear/frequency", "f8", (("mode", len(names)),), "rad/s",
                      "fixed-frame frequency of every multiblade mode, 2 pi linear/frequency (attribute modes)", np.nan),
                attrs={"modes": " ".join(names)}))
    if "hb" in spec.analyses:
        branch = (("branch", spec.analyses["hb"].get("max_branches", DEFAULT_MAX_BRANCHES)),)
        fields.append(Field("physical/hb/lag_amplitude", "f8", branch, "deg",
                            "physical lag amplitude xi~0 / kappa of each limit cycle", np.nan))
        fields += [Field(f"physical/hb/{name}", "f8", branch, units, f"harmonic-balance {what} of each limit cycle",
                         np.nan) for name, units, what in fuselage]
        fields += [
            Field("physical/hb/lam", "f8", branch, "Hz", "fuselage whirl frequency lambda of each limit cycle", np.nan),
            Field("physical/hb/lam_rad_s", "f8", branch, "rad/s", "whirl frequency 2 pi lambda of each limit cycle",
                  np.nan),
            Field("physical/hb/lag_rate_amplitude", "f8", branch, "rad/s",
                  "the lag damper's stroke-rate amplitude: physical lag amplitude x 2 pi (Omega - lambda)", np.nan),
            Field("physical/hb/damper_moment", "f8", branch, "N m",
                  "the lag damper's peak moment (the physical damper law at the stroke-rate amplitude; NaN for an "
                  "elastomeric damper, whose moment is not a law of the rate alone)", np.nan),
        ]
    if "ode" in spec.analyses:
        blade = (("blade", N),)
        fields.append(Field("physical/ode/lag_amplitude", "f8", blade, "deg",
                            "physical lag amplitude over the final window, per blade", np.nan))
        fields += [Field(f"physical/ode/{name}", "f8", (), units, f"{what}: the peak over the final window", np.nan)
                   for name, units, what in fuselage]
        fields += [
            Field("physical/ode/lam", "f8", (), "rad/s", "dominant fuselage frequency 2 pi lambda over the final window",
                  np.nan),
            Field("physical/ode/lag_rate_amplitude", "f8", blade, "rad/s",
                  "peak physical lag rate (the damper's stroke rate) over the final window, per blade", np.nan),
            Field("physical/ode/damper_moment", "f8", blade, "N m",
                  "peak lag-damper moment over the final window, per blade (the law at the peak lag rate; NaN for "
                  "an elastomeric damper, whose moment is not a law of the rate alone)", np.nan),
        ]
    return fields


def _damper_moment(params, blade_inertia, scaled_rate, blade: int | None = None):
    """The physical lag-damper moment [N m] at the scaled lag rate ``scaled_rate`` = kappa xi' [rad/s]
    (>= 0): I_k [2 n_b v + M~(kappa v)] / kappa in seconds, with M~ the model's law (kappa m(v) =
    M~(kappa v), docs/model.md section 1), each blade's I_k, n_b, kappa and law. blade_inertia:
    I_b [kg m^2], one number or one per blade. blade: the blade whose values apply (None: per
    blade, along the last axis of ``scaled_rate``)."""
    from ..models.dampers import blade_damper_moment
    from ..parameters import in_seconds

    p = in_seconds(params)
    coefficients = [getattr(p, name) for name in ("sigma", "m_db", "m0", "d", "s_b")]
    n_b, kappa = p.n_b, params.kappa
    inertia = jnp.broadcast_to(jnp.asarray(blade_inertia, dtype=kappa.dtype), (params.N,))
    if blade is not None:
        coefficients = [c[blade] for c in coefficients]
        n_b, kappa, inertia = n_b[blade], kappa[blade], inertia[blade]
    *coefficients, s_b = coefficients
    if params.blade_damper == "elastomeric":
        # Its moment is spring + dashpot, a function of the lag and its rate together: no law of
        # the peak rate alone (the dashpot's peak and the spring's are a quarter period apart).
        return jnp.full(jnp.shape(scaled_rate), jnp.nan)
    law = blade_damper_moment(params.blade_damper, scaled_rate, *coefficients, s_b=s_b, table=p.damper_table)
    return inertia * (2.0 * n_b * scaled_rate + law) / kappa


def _physical_point(params, Omega, blade_inertia, form: str, linear, modes, hb_result, ode_result) -> dict:
    """The /physical results of one grid point from those of the analyses (``physical_fields``)."""
    two_pi = 2.0 * jnp.pi
    out: dict[str, jax.Array] = {}
    names = (("roll_amplitude", "pitch_amplitude") if form == "rotation"
             else ("hub_displacement_x", "hub_displacement_y"))
    # Form rotation: the fuselage angle [rad] in degrees; form translation: theta = x / (1 m).
    fuselage = jnp.degrees if form == "rotation" else (lambda theta: theta)
    if linear is not None:
        out["physical/linear/critical_frequency"] = two_pi * linear.critical_frequency
        out["physical/linear/growth_rate"] = two_pi * linear.growth_rate
    if modes is not None:
        out["physical/linear/frequency"] = two_pi * modes.frequency
    if hb_result is not None:
        b = hb_result.branches
        out["physical/hb/lag_amplitude"] = jnp.degrees(b.xi0 / params.kappa[0])
        out[f"physical/hb/{names[0]}"] = fuselage(b.theta_x0)
        if params.pitch:
            out[f"physical/hb/{names[1]}"] = fuselage(b.theta_z0)
        out["physical/hb/lam"] = b.lam
        out["physical/hb/lam_rad_s"] = two_pi * b.lam
        scaled_rate = b.xi0 * two_pi * (Omega - b.lam)
        out["physical/hb/lag_rate_amplitude"] = scaled_rate / params.kappa[0]
        out["physical/hb/damper_moment"] = _damper_moment(params, blade_inertia, scaled_rate, blade=0)
    if ode_result is not None:
        out["physical/ode/lag_amplitude"] = ode_result.lag_amplitude_deg
        out[f"physical/ode/{names[0]}"] = fuselage(ode_result.theta_x_amplitude)
        if params.pitch:
            out[f"physical/ode/{names[1]}"] = fuselage(ode_result.theta_z_amplitude)
        out["physical/ode/lam"] = two_pi * ode_result.lam
        out["physical/ode/lag_rate_amplitude"] = ode_result.lag_rate_amplitude / params.kappa
        out["physical/ode/damper_moment"] = _damper_moment(params, blade_inertia, ode_result.lag_rate_amplitude)
    return out


def result_group_attrs(spec: SweepSpec) -> dict[str, dict]:
    """The attributes of the grid's result groups: /ode and /lyapunov say which friction model
    their time integration used (``spec.friction_attributes``: friction, with stick_band or
    sign_smoothing [rad/s]); /linear of a rotor whose blades may differ says it is Floquet analysis
    (method, and why), /hb where harmonic balance does not apply."""
    attrs = {}
    if "linear" in spec.analyses and spec.linear_method == "floquet":
        attrs["linear"] = {"method": "floquet", "method_reason": spec.floquet_reason}
    if "hb" in spec.analyses and spec.dissimilar_blades:
        attrs["hb"] = {"not_applicable": HB_NOT_APPLICABLE_MESSAGE}
    if "ode" in spec.analyses:
        attrs["ode"] = ode_friction(spec)
    if "lyapunov" in spec.analyses:
        attrs["lyapunov"] = lyapunov_friction(spec)
    return attrs


class _Compiled:
    """The compiled vmapped point function of one kernel key: ``jax.jit(jax.vmap(point))`` with
    the base parameters an argument (one compilation per chunk shape)."""

    def __init__(self, point: Callable):
        self.jitted = jax.jit(jax.vmap(point, in_axes=(None, 0)))

    def cache_size(self) -> int:
        return self.jitted._cache_size()

    def __call__(self, base, values: dict) -> dict:
        return self.jitted(base, values)


class ChunkKernel:
    """The compiled kernel of a sweep, bound to its base parameters and the devices it may use.

    ``kernel(values)``: {axis name: (chunk,) values} -> {dataset path: (chunk, ...) numpy array},
    on the first device; ``kernel.dispatch(values, device)`` starts a chunk on ``device`` and
    returns its (not yet computed) arrays at once.
    """

    def __init__(self, compiled: _Compiled, base, devices: Sequence[jax.Device]):
        self.compiled = compiled
        self.devices = tuple(devices)
        self.base = base
        # Inputs are placed on the chunk's device, except for a kernel on the default device
        # alone, where JAX puts them anyway (and one kernel bound to another device, the CPU of a
        # GPU host say, must not run on the default device instead).
        placed = len(self.devices) > 1 or self.devices[0] != jax.local_devices()[0]
        self._base_on = {d: jax.device_put(base, d) for d in self.devices} if placed else {}

    def dispatch(self, values: dict, device: jax.Device | None = None) -> dict[str, jax.Array]:
        """Start the chunk ``values`` on ``device`` (default: the first); JAX computes it in the
        background while the caller goes on."""
        if not self._base_on:
            return self.compiled(self.base, values)
        device = self.devices[0] if device is None else device
        return self.compiled(self._base_on[device], {name: jax.device_put(v, device) for name, v in values.items()})

    def __call__(self, values: dict) -> dict[str, np.ndarray]:
        return jax.device_get(self.dispatch(values))

    def _cache_size(self) -> int:
        """Compiled variants of the kernel (one per chunk shape and device, as ``jax.jit`` counts them)."""
        return self.compiled.cache_size()


def pad_points(values: np.ndarray, size: int) -> np.ndarray:
    """Pad a batch of points to ``size`` by repeating its last point (results of the copies are dropped)."""
    values = np.asarray(values)
    if len(values) == size:
        return values
    return np.concatenate([values, np.repeat(values[-1:], size - len(values), axis=0)])


def concurrent_chunks(devices: Sequence[jax.Device]) -> int:
    """How many chunks are in flight at once on ``devices``: two per GPU (or other accelerator),
    so that one is computed while the other's results are read back and written; one on a CPU
    device, where it already has the cores to itself; one in all for several CPU devices, which
    take turns. They share XLA's CPU thread pool, where jaxlib's batched LAPACK kernels wait for
    pieces of their batch while holding a pool thread: two CPU devices running harmonic-balance
    chunks at once hung (see ``gr_jax.runtime.configure_for_sweeps``), for a gain of 1.11x on 2 cores
    when they did not (benchmarks/RESULTS.md)."""
    if not devices or devices[0].platform == "cpu":
        return 1
    return 2 * len(devices)


def sweep_devices(count: int | None = None) -> tuple[jax.Device, ...]:
    """The devices a sweep runs on: the first ``count`` local devices of JAX's default backend
    (all of them by default). Raises ValueError for a count the host does not have."""
    devices = jax.local_devices()
    if count is None:
        return tuple(devices)
    if not 1 <= count <= len(devices):
        raise ValueError(f"devices: this host has {len(devices)} {devices[0].platform} device(s), "
                         f"cannot use {count}")
    return tuple(devices[:count])


#: Points per chunk on a GPU where neither run.chunk_size nor the caller gives a size (the
#: CPU default, ``spec.DEFAULT_CHUNK_SIZE``, is 256). A chunk is one vmapped program: on a GPU
#: each point is a lane of every operation, and a few hundred lanes leave most of the chip idle
#: while every step still pays its kernel launches. Not yet tuned on a GPU: benchmarks/devices.py
#: measures the rates at several batch sizes on each GPU it finds.
GPU_CHUNK_SIZE = 16384


def default_chunk_size(spec: SweepSpec, devices: Sequence[jax.Device]) -> int | None:
    """The chunk size of a run of ``spec`` on ``devices`` when the caller gives none: None (the
    spec's run.chunk_size, or its default) unless the spec leaves it to the default and the
    devices are GPUs, then ``GPU_CHUNK_SIZE``."""
    if spec.chunk_size_given or not devices or devices[0].platform not in ("gpu", "cuda", "rocm"):
        return None
    return GPU_CHUNK_SIZE


#: The analyses computed per grid point by the kernel (the others run as stages, ``sweep.stages``).
POINT_ANALYSES = ("linear", "hb", "ode", "lyapunov")


def has_point_analyses(spec: SweepSpec) -> bool:
    """Whether the sweep computes anything per grid point; without, every grid field is
    /map/regime = -1 (not computed) and no kernel runs (``placeholder_chunk``)."""
    return any(name in spec.analyses for name in POINT_ANALYSES)


def placeholder_chunk(spec: SweepSpec, points: int) -> dict[str, np.ndarray]:
    """The grid results of ``points`` points of a sweep without point analyses: each field's
    fill value (/map/regime = -1), as the kernel computes them for such a sweep."""
    return {f.path: np.full((points,) + tuple(n for _, n in f.extra_dims), f.fill_value, dtype=f.storage_dtype)
            for f in result_fields(spec)}


#: Compiled kernels of this process, by ``kernel_key``.
_KERNELS: dict[str, _Compiled] = {}


def kernel_key(spec: SweepSpec) -> str:
    """What a compiled kernel depends on: the model structure, the analyses, the axis names and
    whether the gear's friction sticks and slips (``spec.gear_friction``), and for harmonic balance
    which gear coefficients are non-zero on the grid."""
    key = [spec.structure, spec.analyses, list(spec.axis_names), gear_friction(spec.base_params, spec.axes)]
    if "hb" in spec.analyses:  # the harmonic-balance search compiles for the gear terms present
        key.append(list(_hb_options(spec, {}).nonzero))
    if spec.physical:  # the /physical results read the blade inertia and the fuselage form
        key.append(list(_physical_structure(spec)))
    if spec.reduced is not None:  # the scan speeds are constants of a reduced kernel
        key.append([spec.reduced.name, np.asarray(spec.reduced.values, dtype=float).tolist()])
    if spec.samples is not None:  # the draws are an argument; which parameters they set is structure
        key.append([[d.target, d.per_blade] for d in spec.samples.distributions])
    key.append(spec.linear_method)
    return json.dumps(key, sort_keys=True, default=str)


def make_chunk_kernel(spec: SweepSpec, devices: Sequence[jax.Device] | None = None) -> ChunkKernel:
    """The kernel of a sweep: {axis name: (chunk,) values} -> {dataset path: (chunk, ...) array}.

    One compilation per kernel key, chunk shape and device in a process (and on disk across
    processes: the persistent compilation cache); the spec's base parameters are bound as an
    argument. devices: where the chunks run (default: every local device, ``sweep_devices()``).
    """
    enable_compilation_cache()
    key = kernel_key(spec)
    if key not in _KERNELS:
        point = _reduced_point_function(spec) if spec.reduced is not None else _point_function(spec)
        _KERNELS[key] = _Compiled(point)
    return ChunkKernel(_KERNELS[key], kernel_argument(spec), sweep_devices() if devices is None else devices)


def kernel_argument(spec: SweepSpec):
    """What a sweep's kernel is bound to: its base parameters, and for a Monte Carlo sweep also the
    drawn values of every sample ({target: (n,) or (n, N)}), which each point indexes by its
    sample coordinate (``point_rotor``)."""
    if spec.samples is None:
        return spec.base_params
    return spec.base_params, {target: jnp.asarray(values) for target, values in spec.drawn_samples().items()}


def _hb_options(spec: SweepSpec, hb: dict) -> HBOptions:
    """The sweep's harmonic-balance options, with the gear coefficients that are non-zero somewhere
    on the grid as the search's hint (the kernel's values are traced: without it the search
    would compile every variant)."""
    axes = list(spec.axes) + ([spec.reduced] if spec.reduced is not None else [])
    nonzero = nonzero_coefficients(spec.base_params, axes, SEARCH_COEFFICIENTS)
    return HBOptions(**hb, nonzero=nonzero)


def _point_function(spec: SweepSpec) -> Callable:
    """point(base parameters, {axis name: value}) -> {dataset path: value}: every analysis of one point."""
    analyses = spec.analyses
    param_axes = [a.name for a in spec.axes if blade_target(a.name)[0] in PARAMETER_NAMES]
    sampled = spec.samples is not None
    floquet = spec.linear_method == "floquet"
    if floquet:
        from ..analyses.floquet import floquet_stability
    check_blades = spec.dissimilar_blades
    ode = analyses.get("ode")
    options = integration_options(ode, gear_friction(spec.base_params, spec.axes)) if ode is not None else None
    hb = dict(analyses.get("hb", {}))
    lyapunov = analyses.get("lyapunov")
    if "hb" in analyses:
        hb.setdefault("max_branches", DEFAULT_MAX_BRANCHES)
    hb_options = _hb_options(spec, hb) if "hb" in analyses else None
    times = history_times(spec) if ode is not None and "history" in ode else None
    physical = _physical_structure(spec)

    def point(bound, values: dict[str, jax.Array]) -> dict[str, jax.Array]:
        params = point_rotor(bound, values, param_axes, sampled)
        Omega = values["Omega"]
        out: dict[str, jax.Array] = {}
        linear = modes = hb_result = ode_result = None
        if "linear" in analyses and floquet:
            linear = floquet_stability(params, Omega)
            out["linear/growth_rate"] = linear.growth_rate
            out["linear/stable"] = linear.stable.astype(jnp.uint8)
            out["linear/critical_frequency"] = linear.critical_frequency
            out["linear/status"] = linear.status.astype(jnp.int8)
        elif "linear" in analyses:
            linear = linear_growth(params, Omega)
            out["linear/growth_rate"] = linear.growth_rate
            out["linear/stable"] = linear.stable.astype(jnp.uint8)
            out["linear/critical_frequency"] = linear.critical_frequency
        if "linear" in analyses and analyses["linear"].get("modes"):
            modes = linear_modes(params, Omega)
            out["linear/frequency"] = modes.frequency
            out["linear/damping_ratio"] = 100.0 * modes.damping_ratio
            out["linear/uncoupled_frequency"] = modes.uncoupled_frequency
        identical = identical_blades(params) if check_blades else True
        if "hb" in analyses:
            hb_result = limit_cycles(params, Omega, options=hb_options)
            b = hb_result.branches
            empty = lambda x, fill=jnp.nan: x if not check_blades else jnp.where(identical, x, fill)  # noqa: E731
            out["hb/theta_x0"] = empty(b.theta_x0)
            out["hb/xi0"] = empty(b.xi0)
            out["hb/lam"] = empty(b.lam)
            out["hb/converged"] = empty(b.converged.astype(jnp.uint8), 255)
            out["hb/n_branches"] = empty(hb_result.n_branches.astype(jnp.int16), -1)
            if params.pitch:
                out["hb/theta_z0"] = empty(b.theta_z0)
            if check_blades:
                out["hb/status"] = jnp.where(identical, HB_APPLIES, HB_NOT_APPLICABLE).astype(jnp.int8)
        if ode is not None:
            theta_x0 = values.get("theta_x0", ode.get("theta_x0", 0.1))
            theta_z0 = values.get("theta_z0", ode.get("theta_z0", 0.0))
            ode_result = simulate(params, Omega, theta_x0, theta_z0, options=options)
            out["ode/theta_x_amp"] = ode_result.theta_x_amplitude
            out["ode/xi_amp"] = ode_result.lag_amplitude
            out["ode/xi_amp_deg"] = ode_result.lag_amplitude_deg
            out["ode/lam"] = ode_result.lam
            out["ode/inter_blade_phase"] = ode_result.inter_blade_phase
            out["ode/growth_ratio"] = ode_result.growth_ratio
            out["ode/status"] = ode_result.status.astype(jnp.int8)
            if params.pitch:
                out["ode/theta_z_amp"] = ode_result.theta_z_amplitude
            if "history" in ode:
                history = simulate_history(params, Omega, times, theta_x0, theta_z0, options=options)
                out["ode/history/theta_x"] = history.theta_x
                out["ode/history/xi"] = history.xi
                if params.pitch:
                    out["ode/history/theta_z"] = history.theta_z
        if lyapunov is not None:
            theta_x0 = values.get("theta_x0", lyapunov.get("theta_x0", 0.1))
            theta_z0 = values.get("theta_z0", lyapunov.get("theta_z0", 0.0))
            settings = {**LYAPUNOV_DEFAULTS, **{k: v for k, v in lyapunov.items() if k not in ("theta_x0", "theta_z0")}}
            result = largest_lyapunov(params, Omega, theta_x0, theta_z0,
                                      options=LyapunovOptions(save_samples=True, **settings))
            lines = response_lines(result.sample_spacing, result.samples[:, params.N], Omega)
            out["lyapunov/exponent"] = result.exponent
            out["lyapunov/stderr"] = result.stderr
            out["lyapunov/broadband_fraction"] = lines.broadband_fraction
            out["lyapunov/lam"] = lines.lam
            out["lyapunov/lines_present"] = lines.present.astype(jnp.uint8)
            out["lyapunov/max_angle"] = result.max_position
            out["lyapunov/status"] = result.status.astype(jnp.int8)
        if physical is not None:
            out.update(_physical_point(params, Omega, *physical, linear, modes, hb_result, ode_result))
            if check_blades and hb_result is not None:
                for path in [p for p in out if p.startswith("physical/hb/")]:
                    out[path] = jnp.where(identical, out[path], jnp.nan)
        regime = regimes.classify(linear, hb_result, ode_result)
        if check_blades and hb_result is not None:  # where it does not apply, the map is that of the others
            regime = jnp.where(identical, regime, regimes.classify(linear, None, ode_result))
        out["map/regime"] = regime.astype(jnp.int8)
        return out

    return point


def identical_blades(params):
    """Whether every blade coefficient of one (traced) rotor is equal on all its blades."""
    same = jnp.asarray(True)
    for name in BLADE_COEFFICIENTS:
        leaf = getattr(params, name)
        same = same & jnp.all(leaf == leaf[..., :1])
    return same


def point_rotor(bound, values: dict, param_axes: Sequence[str], sampled: bool):
    """The rotor of one grid point: the base parameters with the point's axis values, and for a
    Monte Carlo sweep the drawn values of its sample (``bound`` is then (base, {target: drawn
    values}), the draws indexed by the point's ``sample`` coordinate)."""
    base, table = bound if sampled else (bound, None)
    named = {name: values[name] for name in param_axes}
    if table is not None:
        index = values["sample"].astype(jnp.int32)
        named.update({target: drawn[index] for target, drawn in table.items()})
    return with_values(base, named) if named else base


def history_times(spec: SweepSpec) -> np.ndarray:
    """Times [s] at which a sweep keeps its time histories: uniform over [0, t_end]."""
    ode = spec.analyses["ode"]
    return np.linspace(0.0, integration_options(ode).t_end, ode["history"])
