# Where the model is chaotic: exact lag geometry, small kappa (large physical lag angles) and
# no blade damper. kappa = N S H / (2 J0) sets the physical lag xi = xi~ / kappa; at the preset
# (kappa = 3) there is no chaos, below kappa ~ 0.2 the exact model shows positive exponents
# with a broadband spectrum and lag angles beyond 120 deg (docs/chaos.md).
title: "Lyapunov exponent against kappa: exact geometry, 1.78 and 2.2 Hz"
model:
  preset: tang_dowell_1986
  blade_damper: hydraulic
  geometry: exact
  params: {m_hx: 0.5}
grid:
  kappa: [0.1, 0.15, 0.2, 0.3, 0.5, 1.0, 3.0]
  Omega: [1.78, 2.2]
  sigma: [0.0, 0.4]
analyses:
  lyapunov: {t_transient: 100.0, t_record: 200.0, dt: 0.005, renorm_interval: 0.05, theta_x0: 0.1}
output: lyapunov_kappa.h5
plots: [{kind: lyapunov, x: kappa, curves: sigma, panels: Omega}]
run: {chunk_size: 28}
