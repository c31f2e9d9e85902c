# The classical chart of required blade damping: at each fuselage damping n_x, the smallest
# blade damping n_b that keeps the rotor linearly stable at every speed from 0.3 to 4 Hz. With
# little fuselage damping no blade damping suffices (shaded); just above, the stable window of
# n_b closes from above too (dashed: more n_b couples the blades to the body and destabilises).
title: "Required blade damping against fuselage damping (Tang & Dowell 1986 rotor)"
model:
  preset: tang_dowell_1986
grid:
  Omega: {start: 0.3, stop: 4.0, num: 38}
  n_x: {start: 0.0, stop: 0.3, num: 200}
analyses:
  required: {parameter: n_b, lower: 0.001, upper: 2.0}
output: required_blade_damping.h5
plots: [required]
