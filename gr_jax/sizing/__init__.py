"""Damper sizing: differentiable objectives over a rotor-speed grid (``objectives``) and
at operating points by time integration (``disturbance``), an augmented-Lagrangian optimiser
(``optimizer``), the sizing file (``config``), the proof of an optimum by time integration and a
brute-force grid (``checks``), and the run that records it all (``driver``, ``gr-jax size``).
The names below are the library API on arrays and ``RotorParams``."""

from .objectives import DEFAULT_BETA as DEFAULT_BETA
from .objectives import DEFAULT_P as DEFAULT_P
from .objectives import LAG_STOP_DEG as LAG_STOP_DEG
from .objectives import QUANTITIES as QUANTITIES
from .objectives import apply_design as apply_design
from .objectives import damper_size as damper_size
from .objectives import growth_rate_margin as growth_rate_margin
from .objectives import growth_rates as growth_rates
from .objectives import limit_cycle_amplitudes as limit_cycle_amplitudes
from .objectives import peak_growth_rate as peak_growth_rate
from .objectives import peak_lag_deg as peak_lag_deg
from .objectives import peak_roll_amplitude as peak_roll_amplitude
from .objectives import sizing_quantities as sizing_quantities
from .objectives import smooth_max_gap_bound as smooth_max_gap_bound
from .objectives import smooth_max_lse as smooth_max_lse
from .objectives import smooth_max_pnorm as smooth_max_pnorm
from .objectives import smooth_min_pnorm as smooth_min_pnorm
from .objectives import SMOOTHED as SMOOTHED
from .optimizer import DEFAULT_OPTIMIZER as DEFAULT_OPTIMIZER
from .optimizer import SizingHistory as SizingHistory
from .optimizer import Sharpness as Sharpness
from .optimizer import smoothing_gaps as smoothing_gaps
from .optimizer import SizingProblem as SizingProblem
from .optimizer import SizingResult as SizingResult
from .optimizer import minimize_augmented_lagrangian as minimize_augmented_lagrangian
from .optimizer import progress_line as progress_line
from .optimizer import size_dampers as size_dampers
from .optimizer import sizing_problem as sizing_problem
