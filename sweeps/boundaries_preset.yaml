# Where the boundaries of a stability map lie: rotor speed x blade hydraulic damper, with the
# lines of the linear stability boundary, of where limit cycles exist, and of where the largest
# cycle reaches each acceptable size (limits), refined along the grid lines and stored under
# /map/boundaries.
title: "Boundaries of the map: rotor speed x blade hydraulic damper (m_hx = 0.5)"
model:
  preset: tang_dowell_1986
  blade_damper: hydraulic
  params: {m_hx: 0.5}
grid:
  Omega: {start: 0.9, stop: 3.0, num: 43}
  sigma: {start: 0.2, stop: 2.0, num: 21, spacing: log}
analyses:
  linear: {}
  hb: {}
limits: {lag_deg: 20.0, roll: 0.5}
boundaries: {}
output: boundaries_preset.h5
plots: [map]
run: {chunk_size: 512}
