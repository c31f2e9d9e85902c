"""Classical RK4 as a diffrax solver: the independent reference the tests hold the library's RK4
core (``gr_jax.analyses.rk4``) against. Written here from the textbook tableau, with diffrax's
own stepping, time grid and Hermite interpolation, so that it shares no code with the core."""

from typing import ClassVar

import diffrax
import numpy as np

RK4_TABLEAU = diffrax.ButcherTableau(
    c=np.array([0.5, 0.5, 1.0]),
    b_sol=np.array([1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0]),
    b_error=np.zeros(4),  # no embedded estimate: constant step only
    a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
)


class RK4(diffrax.AbstractERK):
    """Classical 4th-order Runge-Kutta (no error estimate: use with ``ConstantStepSize``)."""

    tableau: ClassVar[diffrax.ButcherTableau] = RK4_TABLEAU
    interpolation_cls: ClassVar = diffrax.ThirdOrderHermitePolynomialInterpolation.from_k

    def order(self, terms):
        return 4
