# The smallest scale s_b of a relief-valve lag damper as tested on a rig (a representative curve) that keeps the peak
# roll limit cycle at or below 0.6 rad between 1.3 and 2.4 Hz, with the preset's landing-gear
# damper (m_hx = 0.5). The table is the damper as tested (s_b = 1): M = c v with c = 1 Hz up to
# the valve's knee at 0.5 Hz rate, then a tenth of that slope. Rates in the model's Hz units,
# moments in Hz^2 (like m_db); the law is extended linearly beyond the last point and oddly to
# v < 0.
title: "Smallest relief-valve lag damper (scale of the tested table) for a peak roll limit cycle <= 0.6 rad"
model:
  preset: tang_dowell_1986
  blade_damper: tabulated
  damper_table: {points: [[0.0, 0.0], [0.25, 0.25], [0.5, 0.5], [1.0, 0.55], [2.0, 0.65], [4.0, 0.85]]}
  params: {m_hx: 0.5}
design: {s_b: {init: 1.0, lower: 0.1, upper: 5.0}}
speeds: {start: 1.3, stop: 2.4, num: 23}           # Hz
objective: {minimize: size}
constraints: {peak_roll_amplitude: {max: 0.6}}
optimizer: {penalty: 100.0}
check: {time_integration: true, speeds: 9, grid: 0}
output: size_relief_valve_damper.h5
