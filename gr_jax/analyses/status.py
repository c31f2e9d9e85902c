"""Outcome codes of the integrations in time: ``simulate`` (diffrax and the fast RK4), Lyapunov
exponents, and what the sweep files store (``/ode/status``, ``/lyapunov/status``).

One set of integers for every integrator, so that a code means the same thing wherever it is
read; ``analyses.time_integration`` documents each code's meaning for a simulation.
"""

STATUS_SETTLED = 0
STATUS_GROWING = 1
STATUS_DECAYING = 2
STATUS_UNBOUNDED = 3
STATUS_SOLVER_FAILURE = 4
STATUS_NAN = 5
#: Name of each status code, indexed by the code.
STATUS_NAMES = ("settled", "growing", "decaying", "unbounded", "solver_failure", "nan")
