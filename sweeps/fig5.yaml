# Paper Fig. 5: blade lag histories at 1.78 Hz: equal amplitudes, 2 pi / 3 phase steps.
title: "Fig. 5: blade motion at 1.78 Hz (sigma = 0.4, m_hx = 0.5)"
model:
  preset: tang_dowell_1986
  blade_damper: hydraulic
  params: {sigma: 0.4, m_hx: 0.5}
grid:
  Omega: [1.78]
analyses:
  ode: {t_end: 130.0, window: 32.0, theta_x0: 0.1, history: 6501}
output: fig5.h5
plots: [time_history]
