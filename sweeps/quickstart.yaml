# The README's main job: limit cycles of the Tang & Dowell (1986) rotor with hydraulic blade
# dampers, by harmonic balance and time integration, and where the rest state is unstable.
title: "Quickstart: hydraulic blade dampers, m_hx = 0.5"
model:
  preset: tang_dowell_1986
  blade_damper: hydraulic
  params: {m_hx: 0.5}
grid:
  Omega: {start: 1.0, stop: 2.8, num: 19}   # Hz
  sigma: [0.2, 0.4, 1.0]
analyses:
  linear: {}
  hb: {}
  ode: {t_end: 130.0, window: 32.0, theta_x0: 0.1}   # s, s, rad
output: quickstart.h5
plots: [amplitude, growth_rate, map, hb_vs_ode]
run: {chunk_size: 64}
