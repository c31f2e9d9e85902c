# Paper Figs. 11-13: dry friction in the blade dampers, roll disturbances theta_x(0) = 0.25,
# 0.30, 0.35 at 1.78 Hz. Harmonic balance puts the threshold (the small, unstable limit cycle)
# at theta_x0 = 0.317 for m_db = 0.03 (an assumed value: the paper does not give its m_db).
title: "Figs. 11-13: dry-friction blade dampers, three roll disturbances at 1.78 Hz"
model:
  preset: tang_dowell_1986
  blade_damper: dry_friction
  params: {m_db: 0.03, m_hx: 0.5}
grid:
  Omega: [1.78]
  theta_x0: [0.25, 0.30, 0.35]
analyses:
  hb: {}
  ode: {t_end: 120.0, window: 30.0, sign_smoothing: 0.01, history: 4801, bound: 1000.0}
output: fig11_13.h5
plots: [time_history]
