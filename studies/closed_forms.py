"""Closed-form region boundaries derived from the model equations (thesis 3.18-3.21, 4.15, 4.18,
4.23), used to check the NLP engine and in the report.  Each function states its range of
validity; outside it the formula is not a boundary (see the report for where the thesis' 3.21
stops being one)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

__all__ = ["ip_one_step_step_sizes", "ip_inf_step_size", "ip_inf_pushoff_corner",
           "lip_one_step_step_sizes", "lip_inf_step_time", "lip_velocity_bound"]


def _phi_of_cos(c: float) -> float:
    return float(np.arccos(np.clip(c, -1, 1)))


def ip_one_step_step_sizes(v0: float, vt: float) -> tuple[float, float]:
    """Band [x_lo, x_hi] of C̄_1^x of the unconstrained IP at v0 for target vt (eqs 3.18a-d):
    x_hi from the tension limits 3.18c, 3.18d; x_lo from 3.18b (v0 < vt, no collision impulse)
    or 3.18a (v0 > vt, zero push-off).  NaN when v0 is not one-step controllable."""
    phi_hi = min(_phi_of_cos((2 + v0**2) / 3), _phi_of_cos((2 + vt**2) / 3))

    def rhs(phi: float) -> float:
        c, s2, c2 = np.cos(phi), np.sin(2 * phi), np.cos(2 * phi)
        if v0 <= vt:   # 3.18b
            return -(2 - 2 * c) * s2**2 + vt**2 * c2**2 - v0**2
        return ((2 - 2 * c) * s2**2 + vt**2) / c2**2 - v0**2 if c2 > 0 else np.inf  # 3.18a

    if v0 == vt:
        phi_lo = 0.0
    else:
        f_hi = rhs(phi_hi)
        if (v0 < vt and f_hi > 0) or (v0 > vt and f_hi < 0):
            return (np.nan, np.nan)
        phi_lo = brentq(rhs, 0.0, phi_hi, xtol=1e-15)
    return 2 * np.sin(phi_lo), 2 * np.sin(phi_hi)


def ip_inf_step_size(v0: np.ndarray) -> np.ndarray:
    """Top of C̄_∞^x (eq. 3.20): x = 2 sin(acos((2 + v0²)/3)), for 0 < v0 < 1."""
    return 2 * np.sin(np.arccos((2 + np.asarray(v0) ** 2) / 3))


def ip_inf_pushoff_corner(v0: np.ndarray) -> np.ndarray:
    """Eq. 3.21 (C.3): the push-off with zero leg tension just before and after heel strike.
    It is the top of C̄_∞^p only where no step with 3.15a and 3.15c both active pushes harder
    (our NLP and brute force find it so for v0 up to about 0.83; see the report)."""
    w = 2 + np.asarray(v0) ** 2
    return np.sqrt(3 / w - w / 3)


def lip_one_step_step_sizes(v0: float, vt: float, x_max: float, t_min: float = 0.0
                            ) -> tuple[float, float]:
    """Band of C̄_1^x of the LIP (eqs 4.15a-e from 4.11-4.12, with t >= t_min): NaN if empty."""
    with np.errstate(invalid="ignore"):
        a = np.sqrt(x_max**2 - vt**2 + v0**2)     # 4.12a: x in [xm - a, xm + a]
        b = np.sqrt(x_max**2 + vt**2 - v0**2)     # 4.12b: x in [xm - b, xm + b]
    lo = max(np.sqrt(max(vt**2 - v0**2, 0)),      # 4.12c
             np.sqrt(max(v0**2 - vt**2, 0)),      # t >= 0 (4.12e)
             x_max - a, x_max - b)
    hi = min(x_max + a, x_max + b)
    if t_min > 0:  # sinh t >= sinh t_min: x² - 2 v0 sinh(t_min) x + vt² - v0² >= 0
        k = v0 * np.sinh(t_min)
        disc = k**2 - vt**2 + v0**2
        if disc > 0:
            r = k + np.sqrt(disc)
            lo = max(lo, r) if k - np.sqrt(disc) <= lo else lo
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
        return (np.nan, np.nan)
    return float(lo), float(hi)


def lip_inf_step_time(v0: np.ndarray, x_max: float) -> np.ndarray:
    """Top of C̄_∞^t (eq. 4.18c): t = asinh(x_max / v0)."""
    return np.arcsinh(x_max / np.asarray(v0))


def lip_velocity_bound(x_max: float, t_min: float) -> float:
    """Right end of C_∞ of the LIP with t >= t_min (eq. 4.23)."""
    return x_max / np.sinh(t_min)
