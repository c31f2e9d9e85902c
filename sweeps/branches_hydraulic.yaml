# Bifurcation diagram: every harmonic-balance branch of the preset by pseudo-arclength
# continuation in Omega, for several blade hydraulic dampers, with the slow-flow stability of
# each point (stable solid, unstable dashed), the folds, and time integration from theta_x(0) =
# 0.1 at the grid speeds. Past the linear band the branch is subcritical: it folds back and
# returns to the upper onset as an unstable (threshold) cycle.
title: "Bifurcation diagram: hydraulic blade dampers (m_hx = 0.5)"
model:
  preset: tang_dowell_1986
  blade_damper: hydraulic
  params: {m_hx: 0.5}
grid:
  Omega: {start: 1.0, stop: 3.2, num: 23}
  sigma: [0.2, 0.4, 1.0]
analyses:
  hb: {}
  ode: {t_end: 130.0, window: 32.0, theta_x0: 0.1}
  branches: {}
output: branches_hydraulic.h5
plots: [bifurcation, amplitude]
run: {chunk_size: 69}
