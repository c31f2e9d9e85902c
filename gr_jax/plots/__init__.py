"""Figures of a sweep: matplotlib only, no pyplot state (each function builds and returns a
``matplotlib.figure.Figure``; saving uses the Agg renderer).

The plots read a :class:`SweepData` (numpy arrays already out of HDF5) and know nothing of files
beyond writing images with :func:`render`.

Every figure has one title (the sweep's title, then what the figure shows, wrapped at word
boundaries: ``_common.figure_title``), one legend inside its axes where it covers no data and
otherwise below them (``_common.place_legend``), and axis scales chosen from the data by one rule:
logarithmic for a positive quantity spanning more than two decades, linear otherwise and for a
quantity that changes sign (``_common.choose_scale``).
"""

from .coleman import coleman as coleman
from .data import SweepData as SweepData
from .figures import (
    amplitude as amplitude,
    bifurcation as bifurcation,
    growth_rate as growth_rate,
    hb_vs_ode as hb_vs_ode,
    lyapunov as lyapunov,
    stability_map as stability_map,
)
from .histories import (
    phase_plane as phase_plane,
    spectrum as spectrum,
    time_history as time_history,
)
from .robustness import probability as probability, quantiles as quantiles
from .render import (
    PLOT_KINDS as PLOT_KINDS,
    PLOTTERS as PLOTTERS,
    default_kinds as default_kinds,
    plot as plot,
    render as render,
)
