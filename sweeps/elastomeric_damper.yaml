# An elastomeric lag damper from its test data: storage stiffness K' and loss factor eta = K''/K'
# against the lag amplitude, measured at 1.3 Hz (near the regressing lag whirl's frequency in
# the rotating frame). Both fall with amplitude, as a filled elastomer's do: the damper gives
# most at small motions. Harmonic balance uses the complex stiffness at the lag amplitude; time
# integration a nonlinear Kelvin-Voigt element fitted exactly to the table (docs/model.md
# section 14); linear stability the element's small-amplitude spring and dashpot. The lag
# damper is the elastomer alone (n_b = 0); the gear keeps the preset's hydraulic damper, which
# holds the motion where the elastomer alone does not.
title: "Elastomeric lag damper from K'(A), eta(A) at 1.3 Hz: limit cycles against rotor speed"
model:
  preset: tang_dowell_1986
  blade_damper: elastomeric
  params: {n_b: 0.0}
  damper_table:
    frequency: 1.3                       # Hz, the test frequency
    columns: [amplitude, storage, loss_factor]
    points:                              # scaled lag amplitude [rad], K' [Hz^2], eta [-]
      - [0.01 , 0.9636, 0.7886]
      - [0.02 , 0.9333, 0.7782]
      - [0.05 , 0.8667, 0.7520]
      - [0.1  , 0.8000, 0.7200]
      - [0.2  , 0.7333, 0.6800]
      - [0.3  , 0.7000, 0.6560]
      - [0.5  , 0.6667, 0.6286]
      - [1.0  , 0.6364, 0.6000]
grid:
  Omega: {start: 1.6, stop: 3.2, num: 33}   # Hz
analyses:
  linear: {}
  hb: {}
  ode: {t_end: 300.0, window: 60.0, theta_x0: 0.1, max_steps: 400000}   # s, s, rad; the element's kinks cost steps
output: elastomeric_damper.h5
plots: [amplitude, hb_vs_ode, growth_rate]
