# The smallest blade (lag) hydraulic damper that keeps the peak roll limit cycle at or below
# 1 rad between 1.2 and 2.6 Hz, with the preset's landing-gear damper (m_hx = 0.5).
title: "Smallest lag damper sigma for a peak roll limit cycle <= 1 rad"
model: {preset: tang_dowell_1986, blade_damper: hydraulic, params: {m_hx: 0.5}}
design: {sigma: {init: 0.5, lower: 0.01, upper: 5.0}}
speeds: {start: 1.2, stop: 2.6, num: 141}         # Hz
objective: {minimize: size}
constraints: {peak_roll_amplitude: {max: 1.0}}
check: {time_integration: true, speeds: 9, grid: 0}
output: size_sigma_roll_limit.h5
