# Paper Figs. 11-13: dry friction in the blade dampers, roll disturbances theta_x(0) = 0.25,
# 0.30, 0.35 at 1.78 Hz. The paper does not give its m_db; with m_db = 0.025 (assumed) the motion
# decays from 0.25 and 0.30 and grows to the large limit cycle from 0.35, the situation of the
# paper's figures. Exact friction (stick and slip): the decaying blades stick at small, unequal
# lag angles, and the stuck, unbalanced rotor keeps a 1/rev roll response of about 2e-3 rad.
# (A scan at 1.78 Hz: m_db = 0.019 grows from all three, 0.021 and 0.023 from 0.30 and 0.35,
# 0.027 from none.) The harmonic-balance threshold cycle has a smaller roll amplitude than the
# disturbance that crosses it: a roll-only disturbance goes mostly into the fuselage mode, which
# the gear damper takes out.
title: "Figs. 11-13: dry-friction blade dampers, three roll disturbances at 1.78 Hz"
model:
  preset: tang_dowell_1986
  blade_damper: dry_friction
  params: {m_db: 0.025, m_hx: 0.5}
grid:
  Omega: [1.78]
  theta_x0: [0.25, 0.30, 0.35]
analyses:
  hb: {}
  ode: {t_end: 120.0, window: 30.0, history: 4801, bound: 1000.0}
output: fig11_13.h5
plots: [time_history]
