"""Outcome codes of every analysis: the one place where the integers and their meanings live.

In the spirit of diffrax's and optimistix's ``RESULTS``: one enumeration type, ``ResultCodes``,
with one instance per analysis. A result says whether it worked one way: an integer ``status``
field holding a code of its analysis's set. The codes are the integers that the sweep and
sizing files store (``/ode/status``, ``/lyapunov/status``, ``/threshold/status``, the threshold
trajectory outcomes, ``/branches/end_reason``), and the files' ``flag_values`` /
``flag_meanings`` attributes and the plots take the names from here.

A member that means the same thing in two sets has the same name and code in both: time
integration and the Lyapunov exponents share ``unbounded`` (3) and ``nan`` (5), and a failed
solve is ``solver_failure`` (4) for time integration and Floquet analysis alike. Where files
written before fix different codes for related outcomes (``failed`` is 3 for one trajectory's
outcome, 4 for a threshold search), each set states its own meaning.

Pure Python (no JAX): storage and plots import it.
"""

from __future__ import annotations

from collections.abc import Iterator
from types import SimpleNamespace

__all__ = [
    "CONTINUATION",
    "FLOQUET",
    "INTEGRATION",
    "LYAPUNOV",
    "OUTCOME",
    "REQUIRED",
    "RESULTS",
    "THRESHOLD",
    "ResultCodes",
]


class ResultCodes:
    """One analysis's set of integer outcome codes, each with a name and a one-line meaning.

    ``codes.settled`` is the integer code of member ``settled`` (a plain ``int``, usable in
    ``jnp.where``); ``codes.names`` are the member names in code order, ``codes.name(code)`` and
    ``codes.meaning(name)`` look one up, and ``flag_values`` / ``flag_meanings`` are the
    CF-style attributes of a dataset that stores the codes.
    """

    def __init__(self, analysis: str, members: tuple[tuple[str, int, str], ...]):
        names = [m[0] for m in members]
        codes = [m[1] for m in members]
        if len(set(names)) != len(names) or len(set(codes)) != len(codes):
            raise ValueError(f"{analysis}: member names and codes must be unique")
        ordered = sorted(members, key=lambda m: m[1])
        self._analysis = analysis
        self._members = {name: (code, meaning) for name, code, meaning in ordered}
        self._by_code = {code: name for name, code, _ in ordered}

    def __getattr__(self, name: str) -> int:
        members = self.__dict__.get("_members", {})
        if name in members:
            return members[name][0]
        raise AttributeError(f"{self.__dict__.get('_analysis', 'codes')}: no outcome named {name!r}")

    def __iter__(self) -> Iterator[tuple[int, str]]:
        """(code, name) pairs in code order."""
        return iter((code, name) for name, (code, _) in self._members.items())

    def __len__(self) -> int:
        return len(self._members)

    def __contains__(self, name: object) -> bool:
        return name in self._members

    def __repr__(self) -> str:
        inner = ", ".join(f"{code} {name}" for code, name in self)
        return f"ResultCodes({self._analysis}: {inner})"

    @property
    def analysis(self) -> str:
        """What the codes are the outcomes of."""
        return self._analysis

    @property
    def names(self) -> tuple[str, ...]:
        """Member names, in code order."""
        return tuple(self._members)

    @property
    def codes(self) -> tuple[int, ...]:
        """The integer codes, ascending."""
        return tuple(code for code, _ in self._members.values())

    def name(self, code: int) -> str:
        """The name of ``code``."""
        return self._by_code[int(code)]

    def meaning(self, name: str) -> str:
        """The one-line meaning of member ``name``."""
        return self._members[name][1]

    def as_dict(self) -> dict[str, int]:
        """{name: code}."""
        return {name: code for name, (code, _) in self._members.items()}

    @property
    def flag_values(self) -> tuple[int, ...]:
        """The codes, as a dataset's ``flag_values`` attribute lists them."""
        return self.codes

    @property
    def flag_meanings(self) -> str:
        """The names, space separated, as a dataset's ``flag_meanings`` attribute."""
        return " ".join(self.names)

    def describe(self) -> str:
        """'0 name, 1 name, ...' for a description text."""
        return ", ".join(f"{code} {name}" for code, name in self)


#: Time integration (``simulate``, ``simulate_history``, the fast RK4): ``/ode/status``.
INTEGRATION = ResultCodes("time integration", (
    ("settled", 0, "integrated to t_end; the final window's amplitude is steady (a limit cycle, or at rest)"),
    ("growing", 1, "integrated to t_end; the window's second half is larger than its first"),
    ("decaying", 2, "integrated to t_end; the window's second half is smaller than its first, above rest"),
    ("unbounded", 3, "an angle passed the bound and the solve stopped early"),
    ("solver_failure", 4, "the solver did not succeed (max_steps reached, step size collapsed)"),
    ("nan", 5, "a non-finite input or state"),
))

#: Largest Lyapunov exponent (``largest_lyapunov``): ``/lyapunov/status``.
LYAPUNOV = ResultCodes("Lyapunov exponent", (
    ("ok", 0, "the record was integrated and the exponent estimated"),
    ("unbounded", 3, "an angle passed the bound"),
    ("nan", 5, "a non-finite input, state or tangent norm"),
))

#: Floquet analysis (``floquet_analysis``): the monodromy integration over one rotor period.
FLOQUET = ResultCodes("Floquet analysis", (
    ("ok", 0, "the monodromy matrix was integrated over one rotor period"),
    ("solver_failure", 4, "the solver did not succeed (max_steps reached, step size collapsed)"),
))

#: One trajectory of a threshold search or basin map (``thresholds.outcome``).
OUTCOME = ResultCodes("trajectory outcome", (
    ("decays", 0, "the trajectory returned to rest (or to the small stable state below the threshold)"),
    ("grows", 1, "the trajectory passed the bound or reached the large cycle"),
    ("undecided", 2, "still near the unstable threshold cycle at t_end"),
    ("failed", 3, "the simulation failed (solver failure, NaN) or the outcome scale is not finite"),
))

#: A disturbance-threshold search (``disturbance_threshold``, the sizing threshold): ``/threshold/status``.
THRESHOLD = ResultCodes("disturbance threshold", (
    ("found", 0, "the range held a change of outcome and the threshold was bracketed"),
    ("always_decays", 1, "even the upper end of the range does not grow"),
    ("always_grows", 2, "even the lower end of the range grows"),
    ("no_cycle", 3, "shape='cycle' but harmonic balance has no threshold cycle"),
    ("failed", 4, "a simulation at an end of the range failed (solver failure, NaN)"),
))

#: Pseudo-arclength continuation (``continue_curve``, ``limit_cycle_branch``): ``/branches/end_reason``.
CONTINUATION = ResultCodes("continuation", (
    ("running", 0, "not ended (never the final status of a returned curve)"),
    ("bound", 1, "a component reached its bound (an onset: amplitude 0); the last point is on it"),
    ("interval", 2, "the parameter left its interval; the last point is on the interval's end"),
    ("max_points", 3, "max_points points were stored (or max_attempts steps tried)"),
    ("step_failure", 4, "the step fell below min_step"),
    ("start_failure", 5, "the start point did not converge"),
))

#: The required value of a parameter (``analyses.required``): ``/required/status``.
REQUIRED = ResultCodes("required value", (
    ("found", 0, "the lower edge of the first stable interval was bracketed and bisected"),
    ("none", 1, "no value in [lower, upper] is stable at every speed of the range"),
    ("stable_at_lower", 2, "already stable at every speed with the parameter at lower"),
    ("failed", 3, "a growth rate of the search was NaN"),
))

#: Every set, by analysis: ``RESULTS.integration.unbounded`` is ``INTEGRATION.unbounded``.
RESULTS = SimpleNamespace(integration=INTEGRATION, lyapunov=LYAPUNOV, floquet=FLOQUET, outcome=OUTCOME,
                          threshold=THRESHOLD, continuation=CONTINUATION, required=REQUIRED)
