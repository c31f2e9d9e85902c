# Scatter of a well-damped design's data: the landing gear's roll frequency and damping, the
# blades' linear lag damper and their hydraulic damper drawn from distributions, 2000 rotors at
# each of 64 rotor speeds (the nominal rotor, n_x = 0.15 Hz and n_b = 0.4 Hz, is stable). Written per sample, and summarised at each speed: the probability of linear
# instability with its exact 95 % interval, the probability of a limit cycle above the limits,
# and the quantiles of the largest cycle's lag and roll amplitudes.
title: "Monte Carlo: scatter of gear and blade dampers about a stable design (2000 rotors)"
model:
  preset: tang_dowell_1986
  blade_damper: hydraulic
  params: {m_hx: 0.5}
grid:
  Omega: {start: 1.0, stop: 3.0, num: 64}   # Hz
samples:
  n: 2000
  seed: 1
  distributions:
    P_x: {normal: {mean: 1.03, std: 0.05}}          # Hz: gear roll stiffness scatter
    n_x: {normal: {mean: 0.15, std: 0.03}}          # Hz: gear damping
    n_b: {lognormal: {mean: 0.4, std: 0.12}}        # Hz: linear lag damping
    sigma: {uniform: [0.3, 0.5]}                    # hydraulic blade damper, all blades alike
limits: {lag_deg: 10.0, roll: 0.1}
analyses:
  linear: {}
  hb: {}
output: monte_carlo_scatter.h5
plots: [probability, quantiles]
run: {chunk_size: 4096}
