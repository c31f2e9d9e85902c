# Bifurcation diagram with dry-friction blade dampers: no small-amplitude onset (friction holds
# small motions), so the branches start from the harmonic-balance solutions at 1.78 Hz: the
# small unstable threshold cycle and the large stable one, which folds twice near 1.26 Hz.
title: "Bifurcation diagram: dry-friction blade dampers (m_db = 0.025, m_hx = 0.5)"
model:
  preset: tang_dowell_1986
  blade_damper: dry_friction
  params: {m_db: 0.025, m_hx: 0.5}
grid:
  Omega: {start: 1.2, stop: 2.6, num: 15}
analyses:
  hb: {}
  ode: {t_end: 100.0, window: 20.0, theta_x0: 0.5, bound: 100.0}
  branches: {start: 1.78}
output: branches_dry_friction.h5
plots: [bifurcation]
