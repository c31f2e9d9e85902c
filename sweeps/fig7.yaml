# Paper Fig. 7: spectrum of the roll motion at 1.78 Hz, sigma = 0, quadratic geometry, with the
# combination lines lambda, Omega, 2 Omega - lambda, 2 Omega, 2 Omega + lambda.
title: "Fig. 7: roll spectrum at 1.78 Hz, sigma = 0, quadratic geometry (m_hx = 0.5)"
model:
  preset: tang_dowell_1986
  blade_damper: hydraulic
  geometry: quadratic
  params: {sigma: 0.0, m_hx: 0.5}
grid:
  Omega: [1.78]
analyses:
  ode: {t_end: 400.0, window: 128.0, theta_x0: 0.1, history: 40001}
output: fig7.h5
plots: [spectrum]
