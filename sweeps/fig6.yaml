# Paper Fig. 6: fuselage phase planes at 1.78 Hz with the second-order lag geometry (q = 1),
# without (sigma = 0) and with (sigma = 0.4) the blade hydraulic damper.
title: "Fig. 6: phase planes at 1.78 Hz, quadratic geometry (m_hx = 0.5)"
model:
  preset: tang_dowell_1986
  blade_damper: hydraulic
  geometry: quadratic
  params: {m_hx: 0.5}
grid:
  Omega: [1.78]
  sigma: [0.0, 0.4]
analyses:
  ode: {t_end: 200.0, window: 64.0, theta_x0: 0.1, history: 20001}
output: fig6.h5
plots: [phase_plane, time_history]
