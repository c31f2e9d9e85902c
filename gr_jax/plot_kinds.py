"""The plot kinds, by the names the CLI and the YAML ``plots`` key use.

Here, below both the sweep spec (which checks a sweep's ``plots``) and ``gr_jax.plots`` (which
draws them), so that neither imports the other for the names.
"""

#: The plot kinds, in the order the plots draw them.
PLOT_KINDS = ("amplitude", "growth_rate", "map", "hb_vs_ode", "time_history", "phase_plane", "spectrum",
              "lyapunov", "bifurcation", "coleman", "required",
              "probability", "quantiles")

#: The kinds that draw a Monte Carlo sweep's summaries over its samples (a ``samples`` section).
SAMPLE_PLOT_KINDS = ("probability", "quantiles")
#: The grid axis of a Monte Carlo sweep's sample index (the sweep spec's ``SAMPLE_AXIS``).
SAMPLE_AXIS = "sample"
#: Most values of the second axis a quantiles plot draws (a column each); fix more with ``select``.
MAX_QUANTILE_COLUMNS = 4

#: More values than this on a plot's panel axis is an error (fix it with ``select``).
MAX_PANELS = 9
