# Basin map at 1.78 Hz: blade dry-friction coefficient x initial roll disturbance. More friction
# raises the disturbance the rotor tolerates; the paper's Figs. 11-13 sit at m_db = 0.025.
title: "Basin map at 1.78 Hz: blade dry friction x roll disturbance"
model:
  preset: tang_dowell_1986
  blade_damper: dry_friction
  params: {m_hx: 0.5}
grid:
  Omega: [1.78]
  m_db: {start: 0.01, stop: 0.05, num: 100}
  theta_x0: {start: 0.05, stop: 0.6, num: 100}
analyses:
  hb: {}
  ode: {t_end: 100.0, window: 20.0, bound: 100.0}
  threshold: {lower: 0.05, upper: 1.5}
output: mdb_disturbance_dry.h5
plots: [{kind: map, x: m_db, y: theta_x0, select: {Omega: 1.78}}]
run: {chunk_size: 64}
