# Two dampers at once: the blade (lag) hydraulic damper sigma and the landing-gear roll damper
# m_hx, minimising the weighted damper size sigma + 2 m_hx under the peak roll limit cycle
# <= 1 rad between 1.2 and 2.6 Hz. A unit of m_hx is weighted twice a unit of sigma (one
# landing-gear damper against a damper on each blade, of a larger stroke).
title: "Smallest weighted size sigma + 2 m_hx for a peak roll limit cycle <= 1 rad"
model: {preset: tang_dowell_1986, blade_damper: hydraulic}
design:
  sigma: {init: 1.0, lower: 0.01, upper: 5.0}
  m_hx: {init: 0.5, lower: 0.0, upper: 2.0}
speeds: {start: 1.2, stop: 2.6, num: 141}         # Hz
objective: {minimize: size, weights: {sigma: 1.0, m_hx: 2.0}}
constraints: {peak_roll_amplitude: {max: 1.0}}
check: {time_integration: true, speeds: 9, grid: 0}
output: size_sigma_mhx_roll_limit.h5
