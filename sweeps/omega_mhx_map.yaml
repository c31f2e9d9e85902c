# Rotor speed x landing-gear hydraulic damper, blade damper sigma = 0.4.
title: "Stability map: rotor speed x landing-gear hydraulic damper (sigma = 0.4)"
model:
  preset: tang_dowell_1986
  blade_damper: hydraulic
  params: {sigma: 0.4}
grid:
  Omega: {start: 0.9, stop: 3.0, num: 211}
  m_hx: {start: 0.0, stop: 2.0, num: 41}
analyses:
  linear: {}
  hb: {}
output: omega_mhx_map.h5
plots: [map, amplitude]
run: {chunk_size: 1024}
