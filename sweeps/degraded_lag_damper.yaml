# One lag damper degrading: blade 0's viscous damper from 100 % (n_b = 0.3 Hz, like the other
# two blades) down to 0 % (failed), over the rotor-speed range. The blades then differ, so the
# linear stability is a Floquet analysis of the rotating-frame equations (chosen by the sweep
# and recorded in /linear), time integration runs each blade with its own damper, and harmonic
# balance (identical blades) applies only on the 100 % line: elsewhere hb/status says
# not_applicable.
title: "Blade 0's lag damper from 100 % to 0 % (viscous, n_b = 0.3 Hz; gear n_x = 0.2 Hz, m_hx = 0.5)"
model:
  preset: tang_dowell_1986
  blade_damper: viscous
  params: {n_b: 0.3, n_x: 0.2}
grid:
  Omega: {start: 1.0, stop: 3.0, num: 41}       # Hz
  "n_b[0]": {start: 0.3, stop: 0.0, num: 16}    # Hz: blade 0's damper, 100 % to 0 % of nominal
analyses:
  linear: {}
  hb: {}
  ode: {t_end: 240.0, window: 60.0, theta_x0: 0.01}   # s, s, rad
output: degraded_lag_damper.h5
plots: [map, growth_rate]
run: {chunk_size: 128}
