# Paper Fig. 3: blade damping alone (sigma = 1, no landing-gear damper). At this preset the
# amplitude is large: with m_hx = 0 the equations are homogeneous and it scales as 1 / sigma.
title: "Fig. 3: blade damper alone (sigma = 1, m_hx = 0)"
model:
  preset: tang_dowell_1986
  blade_damper: hydraulic
  params: {sigma: 1.0, m_hx: 0.0}
grid:
  Omega: {start: 1.0, stop: 2.9, num: 191}
analyses:
  linear: {}
  hb: {}
output: fig3.h5
plots: [amplitude, growth_rate]
