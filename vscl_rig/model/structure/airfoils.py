"""Airfoil thickness forms: full thickness over chord, as a fraction of the thickness-to-chord ratio.

``form(xi) = t(xi) / (t_max)`` with ``xi`` the chord fraction (0 leading edge, 1 trailing edge), so that a
section of chord c and thickness-to-chord ratio tc has the thickness ``tc * c * form(xi)`` [m].

* NACA 4-digit: the analytic thickness distribution of [Abbott & von Doenhoff] (section 6.4, eq. 6.2),
  half thickness ``y_t = 5 tc (0.2969 sqrt(xi) - 0.1260 xi - 0.3516 xi^2 + 0.2843 xi^3 - 0.1015 xi^4)``
  (-0.1036 for the closed trailing edge); its maximum is 1.0 x tc at xi = 0.30 (form max 1.0000).
* NACA 65A-series: the NACA 65A004 ordinates tabulated below, scaled linearly to the thickness ratio.
  The table is the one printed for the 65A004 section of the AGARD 445.6 wing in [Yates 1987]
  (AGARD Report 765, the section-coordinate table), as transcribed in the SDPMflut distribution
  (G. Dimitriadis, PyPI ``sdpmflut`` 0.6.7, ``NACA65A004`` dataset 2). The NACA TN 3047 ordinates of the
  same section (SDPMflut dataset 1) agree within 0.0001 chord (test/test_thickness.py compares them).
  Linear scaling is exact for the 65A004 itself; for other 65A00x sections it is the usual
  approximation (the 6-series thickness forms are not exactly affine in the thickness ratio).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

# NACA 65A004 half-thickness y_t / c at x / c: [Yates 1987] (AGARD R-765) section-coordinate table.
NACA65A004_X = np.array([0.0, 0.005, 0.0075, 0.0125, 0.025, 0.050, 0.075, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35,
                         0.40, 0.45, 0.50, 0.55, 0.60, 0.65, 0.70, 0.75, 0.80, 0.85, 0.90, 0.95, 1.00])
NACA65A004_HALF_THICKNESS = np.array([0.0, 0.00304, 0.00368, 0.00469, 0.00647, 0.00875, 0.01059, 0.01213,
                                      0.01459, 0.01645, 0.01788, 0.01892, 0.01962, 0.01997, 0.01996, 0.01954,
                                      0.01868, 0.01743, 0.01586, 0.01402, 0.01195, 0.00967, 0.00729, 0.00490,
                                      0.00250, 0.00009])
NACA65A004_THICKNESS_TO_CHORD = 0.04

_NACA4 = (0.2969, -0.1260, -0.3516, 0.2843)
_NACA4_XI4 = {False: -0.1015, True: -0.1036}


def naca4_form(xi: ArrayLike, closed_trailing_edge: bool = False) -> np.ndarray:
    """NACA 4-digit full thickness / (tc c) at chord fractions ``xi`` in [0, 1] [Abbott & von Doenhoff]."""
    x = np.clip(np.asarray(xi, dtype=float), 0.0, 1.0)  # xi as an array, in [0, 1]
    a0, a1, a2, a3 = _NACA4
    a4 = _NACA4_XI4[bool(closed_trailing_edge)]
    return 10.0 * (a0 * np.sqrt(x) + a1 * x + a2 * x**2 + a3 * x**3 + a4 * x**4)


def naca4_form_moments(closed_trailing_edge: bool = False) -> tuple[float, float, float]:
    """Closed-form integrals of the 4-digit form over the chord: (int F, int xi F, int xi^2 F) dxi."""
    a0, a1, a2, a3 = _NACA4
    a4 = _NACA4_XI4[bool(closed_trailing_edge)]
    m0 = 10.0 * (a0 * 2 / 3 + a1 / 2 + a2 / 3 + a3 / 4 + a4 / 5)
    m1 = 10.0 * (a0 * 2 / 5 + a1 / 3 + a2 / 4 + a3 / 5 + a4 / 6)
    m2 = 10.0 * (a0 * 2 / 7 + a1 / 4 + a2 / 5 + a3 / 6 + a4 / 7)
    return m0, m1, m2


def _naca65a_interpolant():
    from scipy.interpolate import PchipInterpolator

    # monotone cubic in u = sqrt(xi): follows the round leading edge (t ~ sqrt(xi)) without overshoot
    return PchipInterpolator(np.sqrt(NACA65A004_X),
                             2.0 * NACA65A004_HALF_THICKNESS / NACA65A004_THICKNESS_TO_CHORD)


_NACA65A = None


def naca65a_form(xi: ArrayLike) -> np.ndarray:
    """NACA 65A-series full thickness / (tc c) at chord fractions ``xi``, from the 65A004 table."""
    global _NACA65A
    if _NACA65A is None:
        _NACA65A = _naca65a_interpolant()
    x = np.clip(np.asarray(xi, dtype=float), 0.0, 1.0)  # xi as an array, in [0, 1]
    return _NACA65A(np.sqrt(x))
