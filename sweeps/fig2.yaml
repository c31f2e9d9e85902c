# Paper Fig. 2: limit-cycle amplitude against rotor speed for several blade hydraulic dampers,
# nonlinear landing-gear damper m_hx = 0.5 (harmonic balance).
title: "Fig. 2: limit cycles for several blade dampers (m_hx = 0.5)"
model:
  preset: tang_dowell_1986
  blade_damper: hydraulic
  params: {m_hx: 0.5}
grid:
  Omega: {start: 1.0, stop: 2.9, num: 191}
  sigma: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
analyses:
  linear: {}
  hb: {}
output: fig2.h5
plots: [amplitude, map]
run: {chunk_size: 512}
