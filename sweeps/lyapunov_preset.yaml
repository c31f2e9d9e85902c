# Chaos at the preset? The paper saw aperiodic motion at 1.78 Hz with sigma = 0 and its
# second-order geometry (Figs. 6-7). Largest Lyapunov exponent over rotor speed x blade damper,
# quadratic geometry, kappa = 3 (assumed). This model finds none: every exponent is 0 within its
# bound (a quasi-periodic torus), or negative where the whirl locks to the rotor (lambda/Omega =
# 3/5). docs/chaos.md has the investigation.
title: "Lyapunov map at the preset: quadratic geometry, kappa = 3"
model:
  preset: tang_dowell_1986
  blade_damper: hydraulic
  geometry: quadratic
  params: {m_hx: 0.5}
grid:
  Omega: [1.2, 1.4, 1.6, 1.78, 2.0, 2.2, 2.4, 2.6]
  sigma: [0.0, 0.1, 0.2, 0.4]
analyses:
  lyapunov: {t_transient: 100.0, t_record: 200.0, dt: 0.005, renorm_interval: 0.05, theta_x0: 0.1}
output: lyapunov_preset.h5
plots: [{kind: lyapunov, x: Omega, curves: sigma}]
run: {chunk_size: 32}
