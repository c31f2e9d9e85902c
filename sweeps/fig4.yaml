# Paper Fig. 4: harmonic balance against time integration, sigma = 0.4, m_hx = 0.5.
title: "Fig. 4: harmonic balance against time integration (sigma = 0.4, m_hx = 0.5)"
model:
  preset: tang_dowell_1986
  blade_damper: hydraulic
  params: {sigma: 0.4, m_hx: 0.5}
grid:
  Omega: {start: 1.0, stop: 2.8, num: 37}
analyses:
  linear: {}
  hb: {}
  ode: {t_end: 160.0, window: 32.0, theta_x0: 0.1}
output: fig4.h5
plots: [hb_vs_ode, amplitude]
run: {chunk_size: 64}
