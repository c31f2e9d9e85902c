# Rotor speed x initial roll disturbance with dry-friction blade dampers: where the rotor returns
# to rest and where it jumps to the large limit cycle (time integration), with the harmonic-
# balance limit cycles for reference.
title: "Basin map: rotor speed x roll disturbance, dry-friction blade dampers (m_db = 0.025)"
model:
  preset: tang_dowell_1986
  blade_damper: dry_friction
  params: {m_db: 0.025, m_hx: 0.5}
grid:
  Omega: {start: 1.2, stop: 2.6, num: 29}
  theta_x0: {start: 0.05, stop: 0.6, num: 23}
analyses:
  linear: {}
  hb: {}
  ode: {t_end: 100.0, window: 25.0, sign_smoothing: 0.01, bound: 1000.0}
output: omega_disturbance_dry.h5
plots: [map]
run: {chunk_size: 128}
