# Hammond's rotor (sweeps/hammond.yaml) with a lag damper that has a pressure-relief valve,
# from its measured force-velocity curve (relief_valve_damper.csv beside this file, SI units). Below the
# valve's cracking rate the damper is the viscous one that makes the rotor stable at every speed,
# so the linear analysis (the slope at rest) sees a stable rotor; once the valve opens the damper
# gives much less, and harmonic balance finds the limit cycles that a large enough disturbance
# reaches. The grid scales the damper (s_b: 1 = as measured).
title: "Hammond's rotor, lag damper with a relief valve (from a table): damper size against rotor speed"
model:
  blade_damper: tabulated
  damper_table:
    file: relief_valve_damper.csv         # lag rate [rad/s] -> damper moment [N m]
  physical:
    N: 4
    blade_mass_moment: 289.1     # kg m, about the lag hinge
    blade_inertia: 1084.7        # kg m^2, about the lag hinge
    blade_mass: 94.9             # kg (moves with the hub)
    hinge_offset: 0.3048         # m
    hub_mass_x: 8026.6           # kg
    hub_stiffness_x: 1240481.8   # N/m
    hub_damping_x: 51078.7       # N s/m
    hub_mass_y: 3283.6           # kg
    hub_stiffness_y: 1240481.8   # N/m
    hub_damping_y: 25539.3       # N s/m
grid:
  Omega: {start: 0.8, stop: 7.2, num: 65}   # Hz (5 - 45 rad/s)
  s_b: {start: 0.25, stop: 2.0, num: 15}    # scale of the measured damper
analyses:
  linear: {}
  hb: {}
output: relief_valve_damper.h5
plots:
  - map
  - {kind: amplitude, select: {s_b: 1.0}}
