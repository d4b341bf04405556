# SPDX-License-Identifier: Apache-2.0
"""Statistics of the thesis' experiments: convergence, t-tests, % of peak and the ch. 5-6 fits.

- :func:`convergence`: stride-wise RMS error (RMS-E) and RMS error of the average stride
  (RMS-E AVG) over 20-stride windows, each fitted with ``y = c + a exp(-k / tau)`` (thesis Fig. S4,
  "each dot denotes the RMS-E or RMS-E AVG for a 20-step period starting from the stride number
  on the x-axis; solid lines are the exponential fits").
- :func:`ttest_unpaired`: unpaired two-sample t-test (ch. 4.2.5, alpha = 0.05; Tables SII-SV).
- :func:`pct_of_peak`: an error as % of the peak desired torque (Table 4.5), whose denominator
  is :func:`average_stride_peak_nm`, the peak of the average desired stride.
- :func:`quadratic_log_fit`: second-order polynomial in ``ln(K_l / K_l,opt)`` and its minimum
  (ch. 5.3).
- :func:`linear_fit`: ``e = a |K_t - K_des| + b``, eq. 6.35, with R^2.
- :func:`inverse_fit_shared_offset`: ``K_p,opt = sigma_c / K_t + lambda`` per curve ``c`` with one
  ``lambda`` shared by all curves of a type, eq. 6.25 as fitted in ch. 6.3.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.optimize as spo
import scipy.stats as sps

from exo_low_level.core.metrics import average_stride_rmse_nm, stride_rmse_nm


def pct_of_peak(value_nm: float, peak_nm: float) -> float:
    """``100 value / peak`` (nan if the peak is not positive).

    Table 4.5's "% of peak" divides the stride RMS error by the peak of the AVERAGE desired
    torque (:func:`average_stride_peak_nm`), not by the highest instantaneous desired torque: under
    EMG control a single stride reaching the 60 N m cap would otherwise set the scale.
    """
    return 100.0 * float(value_nm) / float(peak_nm) if peak_nm > 0.0 else math.nan


def average_stride(signals: Sequence[np.ndarray]) -> np.ndarray:
    """Mean over strides at each sample since heel strike, over the shortest stride's length.

    The alignment of ch. 4.2.5 ("taking the mean across all strides at each instant in time"),
    the same as :func:`exo_low_level.core.metrics.average_stride_rmse_nm` uses.
    """
    if not signals:
        raise ValueError('need at least one stride')
    n = min(len(s) for s in signals)
    if n == 0:
        raise ValueError('a stride has no samples')
    return np.mean([np.asarray(s[:n], float) for s in signals], axis=0)


def average_stride_peak_nm(desired: Sequence[np.ndarray]) -> float:
    """Peak of the average desired stride: the denominator of Table 4.5's "% of peak"."""
    return float(average_stride(desired).max())


def r_squared(y: np.ndarray, y_fit: np.ndarray) -> float:
    """Coefficient of determination ``1 - SS_res / SS_tot`` (nan for constant y)."""
    y = np.asarray(y, float)
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    if ss_tot <= 0.0:
        return math.nan
    return 1.0 - float(np.sum((y - np.asarray(y_fit, float)) ** 2)) / ss_tot


def ttest_unpaired(a: Sequence[float], b: Sequence[float], equal_var: bool = True,
                   ) -> dict[str, float]:
    """Unpaired t-test of the means of ``a`` and ``b`` (Student's by default, ch. 4.2.5).

    Returns:
        dict with ``t``, ``p`` (two-sided), ``mean_a``, ``mean_b``, ``n_a``, ``n_b``.
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    if a.size < 2 or b.size < 2:
        raise ValueError(f'need at least 2 values per group, got {a.size} and {b.size}')
    res = sps.ttest_ind(a, b, equal_var=equal_var)
    return {'t': float(res.statistic), 'p': float(res.pvalue), 'mean_a': float(a.mean()),
            'mean_b': float(b.mean()), 'n_a': int(a.size), 'n_b': int(b.size)}


def _exp_model(k: np.ndarray, c: float, a: float, tau: float) -> np.ndarray:
    return c + a * np.exp(-k / tau)


def exponential_fit(x: Sequence[float], y: Sequence[float]) -> dict[str, float]:
    """Least-squares fit of ``y = c + a exp(-x / tau)`` (Fig. S4).

    Returns:
        ``c`` (asymptote), ``a`` (initial excess), ``tau`` (strides), ``r2``; all nan when the fit
        fails or there are fewer than 4 points.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    nan = {'c': math.nan, 'a': math.nan, 'tau': math.nan, 'r2': math.nan}
    if x.size < 4 or not np.all(np.isfinite(y)):
        return nan
    span = max(float(x.max() - x.min()), 1.0)
    c0 = float(y[-max(1, y.size // 4):].mean())
    p0 = (c0, float(y[0] - c0), span / 4.0)
    try:
        popt, _ = spo.curve_fit(_exp_model, x - x.min(), y, p0=p0,
                                bounds=([-np.inf, -np.inf, 1e-3], [np.inf, np.inf, 1e3 * span]),
                                maxfev=5000)
    except (RuntimeError, ValueError):
        return nan
    c, a, tau = (float(v) for v in popt)
    return {'c': c, 'a': a, 'tau': tau, 'r2': r_squared(y, _exp_model(x - x.min(), *popt))}


def convergence(strides: Sequence[tuple[np.ndarray, np.ndarray]], block: int = 20,
                step: int | None = None) -> dict[str, Any]:
    """RMS-E and RMS-E AVG over windows of ``block`` strides, and their exponential fits.

    Args:
        strides: [(measured_nm, desired_nm)] per stride, in order from the first stride.
        block: strides per window (Fig. S4: 20).
        step: first stride of consecutive windows differ by ``step`` (default ``block``:
            non-overlapping blocks).

    Returns:
        ``start_stride`` (first stride of each window), ``rmse_nm`` (mean stride RMS error of the
        window), ``rmse_avg_nm`` (RMS error of the window's average stride) and ``fit_rmse`` /
        ``fit_rmse_avg`` (:func:`exponential_fit` of each against ``start_stride``).
    """
    step = block if step is None else step
    if block < 1 or step < 1:
        raise ValueError(f'block and step must be >= 1, got {block!r}, {step!r}')
    starts = list(range(0, len(strides) - block + 1, step))
    rmse, rmse_avg = [], []
    for s in starts:
        window = strides[s:s + block]
        rmse.append(float(np.mean([stride_rmse_nm(m, d) for m, d in window])))
        rmse_avg.append(float(average_stride_rmse_nm([m for m, _ in window],
                                                     [d for _, d in window])))
    return {'block': block, 'step': step, 'start_stride': starts, 'rmse_nm': rmse,
            'rmse_avg_nm': rmse_avg, 'fit_rmse': exponential_fit(starts, rmse),
            'fit_rmse_avg': exponential_fit(starts, rmse_avg)}


def linear_fit(x: Sequence[float], y: Sequence[float]) -> dict[str, float]:
    """Ordinary least squares ``y = a x + b`` (eq. 6.35 with ``x = |K_t - K_des|``) and R^2."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if x.size < 2:
        raise ValueError(f'need at least 2 points, got {x.size}')
    res = sps.linregress(x, y)
    return {'a': float(res.slope), 'b': float(res.intercept),
            'r2': float(res.rvalue ** 2) if np.isfinite(res.rvalue) else math.nan,
            'p': float(res.pvalue), 'n': int(x.size)}


def quadratic_log_fit(ratio: Sequence[float], error: Sequence[float]) -> dict[str, float]:
    """Fit ``e = c2 u^2 + c1 u + c0``, ``u = ln(K_l / K_l,opt)``, and locate its minimum (ch. 5.3).

    Returns:
        ``c2``, ``c1``, ``c0``, ``r2``; ``optimum_ratio = exp(-c1 / (2 c2))`` when the parabola is
        convex (``c2 > 0``), else nan; ``optimum_ratio_in_range``: the ratio minimizing the fitted
        curve over the tested range (defined in every case); and
        ``pct_increase_per_doubling``: the fitted error increase going from the optimum to twice
        it, in % of the error at the optimum (ch. 5.3: "a 100 % increase in learning gain only
        results in a 4.54 % increase").
    """
    u = np.log(np.asarray(ratio, float))
    e = np.asarray(error, float)
    if u.size < 3:
        raise ValueError(f'need at least 3 points, got {u.size}')
    c2, c1, c0 = (float(v) for v in np.polyfit(u, e, 2))
    grid = np.linspace(u.min(), u.max(), 2001)
    fitted = np.polyval([c2, c1, c0], grid)
    u_in = float(grid[int(np.argmin(fitted))])
    out = {'c2': c2, 'c1': c1, 'c0': c0, 'r2': r_squared(e, np.polyval([c2, c1, c0], u)),
           'optimum_ratio': math.nan, 'optimum_ratio_in_range': math.exp(u_in),
           'pct_increase_per_doubling': math.nan}
    if c2 > 0.0:
        u_opt = -c1 / (2.0 * c2)
        out['optimum_ratio'] = math.exp(u_opt)
        e_opt = c2 * u_opt ** 2 + c1 * u_opt + c0
        if e_opt > 0.0:
            out['pct_increase_per_doubling'] = 100.0 * c2 * math.log(2.0) ** 2 / e_opt
    return out


def inverse_fit_shared_offset(groups: dict[str, tuple[Sequence[float], Sequence[float]]],
                              ) -> dict[str, Any]:
    """Eq. 6.25, ``K_p,opt = sigma_c / K_t + lambda``, one sigma per group, one shared lambda.

    Linear least squares in (sigma_1 .. sigma_n, lambda).

    Args:
        groups: curve id -> (K_t values, best K_p values).

    Returns:
        ``lambda``, ``sigma`` (per group), ``r2`` (per group, of its own points) and ``r2_all``.
    """
    names = list(groups)
    rows, ys, owner = [], [], []
    for j, name in enumerate(names):
        kt, kp = (np.asarray(v, float) for v in groups[name])
        if kt.size != kp.size or np.any(kt <= 0.0):
            raise ValueError(f'group {name!r}: K_t must be > 0 and match K_p in length')
        for k, p in zip(kt, kp):
            row = np.zeros(len(names) + 1)
            row[j] = 1.0 / k
            row[-1] = 1.0
            rows.append(row)
            ys.append(p)
            owner.append(name)
    a = np.array(rows)
    y = np.array(ys)
    if a.shape[0] <= a.shape[1]:
        raise ValueError(f'need more points ({a.shape[0]}) than unknowns ({a.shape[1]})')
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    fitted = a @ coef
    own = np.array(owner)
    return {'lambda': float(coef[-1]),
            'sigma': {n: float(coef[j]) for j, n in enumerate(names)},
            'r2': {n: r_squared(y[own == n], fitted[own == n]) for n in names},
            'r2_all': r_squared(y, fitted)}
