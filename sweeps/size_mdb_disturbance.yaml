# The smallest dry-friction blade damper m_db (no hydraulic part, sigma = 0) that keeps the rotor
# safe against a roll disturbance theta_x(0) up to 0.3 rad at the paper's 1.78 Hz (Figs. 11-13):
# the smallest disturbance that reaches the large limit cycle, by time integration, must be at
# least 0.3 rad. Landing-gear damper of the preset (m_hx = 0.5).
title: "Smallest friction damper m_db safe against a 0.3 rad roll disturbance at 1.78 Hz"
model: {preset: tang_dowell_1986, blade_damper: dry_friction, params: {m_hx: 0.5}}
design: {m_db: {init: 0.04, lower: 0.005, upper: 0.05}}
speeds: {start: 1.2, stop: 2.6, num: 141}         # Hz: the before/after limit-cycle curves only
operating_points: [1.78]                          # Hz: where the threshold is judged
objective: {minimize: size}
constraints: {disturbance_threshold: {min: 0.3}}
disturbance: {lower: 0.05, upper: 2.0}
check: {time_integration: true}
output: size_mdb_disturbance.h5
