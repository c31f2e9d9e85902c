# Basin map: rotor speed x initial roll disturbance with dry-friction blade dampers. Where the
# rotor returns to rest and where it jumps to the large limit cycle (time integration, point by
# point), the disturbance threshold per rotor speed by bisection, and the harmonic-balance
# threshold cycle with the speeds where it agrees with the time-domain one within 10 %.
title: "Basin map: rotor speed x roll disturbance, dry-friction blade dampers (m_db = 0.025)"
model:
  preset: tang_dowell_1986
  blade_damper: dry_friction
  params: {m_db: 0.025, m_hx: 0.5}
grid:
  Omega: {start: 1.3, stop: 2.5, num: 100}
  theta_x0: {start: 0.05, stop: 0.6, num: 100}
analyses:
  hb: {}
  ode: {t_end: 100.0, window: 20.0, bound: 100.0}
  threshold: {lower: 0.05, upper: 1.5}
output: omega_disturbance_dry.h5
plots: [map]
run: {chunk_size: 64}
