# A map the paper could not afford: rotor speed x blade hydraulic damper (harmonic balance and
# the multiblade boundary).
title: "Stability map: rotor speed x blade hydraulic damper (m_hx = 0.5)"
model:
  preset: tang_dowell_1986
  blade_damper: hydraulic
  params: {m_hx: 0.5}
grid:
  Omega: {start: 0.9, stop: 3.0, num: 211}
  sigma: {start: 0.05, stop: 2.0, num: 40, spacing: log}
analyses:
  linear: {}
  hb: {}
output: omega_sigma_map.h5
plots: [map, amplitude]
run: {chunk_size: 1024}
