# How much blade and gear damping keeps the viscous preset stable at every rotor speed of
# 0.3 - 4 Hz: each point of the n_b x n_x map holds the worst growth rate over the range,
# refined between the 38 scan speeds (reduce: Omega), and the map's stability boundary is
# refined along the grid lines (boundaries).
title: "How much damping is enough: the worst growth rate over 0.3 - 4 Hz"
model:
  preset: tang_dowell_1986
  blade_damper: viscous
grid:
  Omega: {start: 0.3, stop: 4.0, num: 38}
  n_b: {start: 0.005, stop: 0.3, num: 200}
  n_x: {start: 0.005, stop: 0.3, num: 200}
reduce: Omega
boundaries: {}
analyses:
  linear: {}
output: worst_case_dampers.h5
plots: [map]
