# SPDX-License-Identifier: Apache-2.0
"""PD* gain tuning of thesis ch. 4.2.5 as a pure function over an injected experiment.

ch. 4.2.5 ("a variant of the Ziegler-Nichols method"): 1. all gains zero; 2. raise the
proportional gain until significant oscillations; 3. record gain and oscillation period and
estimate the proportional and damping gains; 4. fine-tune. ``run(kp, kd)`` is one experiment
(the lead wires it to the simulated plant): it returns the torque error trace (N m), either one
array or a sequence of stride-wise stance segments, sampled at ``dt_s``.

Oscillation level (ch. 6.2.6, Fig. 6.5): per stance segment, high-pass the error at 10 Hz, FFT,
energy spectral density ``|X(f)|**2 Ts**2``, integrated over frequency (N**2 m**2 s); the level
is the mean over segments. The thesis does not give the filter: a 2nd-order Butterworth applied
forward and backward (zero phase) is used.

Rules used (the thesis gives none; doc/controllers.md):
- step 2: K_p from ``kp_start`` times ``kp_factor`` until the level exceeds
  ``oscillation_threshold``, then ``bisection_steps`` geometric bisections between the last quiet
  and the first oscillating gain; K_u is the smallest oscillating gain found, T_u the period of
  the spectral peak above the cut-off of its error (parabolic interpolation of the peak);
- step 3, classic Ziegler-Nichols PD: ``K_p = 0.8 K_u``, ``T_d = T_u / 8``; damping injection
  acts on the pulley velocity, ``dtheta_p ~ de_tau/dt / K_t`` (eq. 4.6 with the ankle still), so
  the derivative term ``K_p T_d de/dt`` becomes ``K_d = K_p T_d K_t``;
- step 4: coordinate search on K_p and K_d with multiplicative steps ``fine_steps``, accepting a
  change if it lowers the RMS error without raising the level above the threshold.

Learning-gain step (ch. 4.2.5: "The iterative learning gain in L7 was tuned such that steady
state was reached at approximately 10 strides, which led to a value of K_I that was about one
tenth the tuned value of K_p"), :func:`tune_learning_gain`. ``run(K_l)`` is one experiment from
an empty learned trajectory; it returns the stride-wise RMS torque error of consecutive strides
from the first (unlearned) one. The thesis defines neither "steady state" nor how it was judged;
here (doc/learning_gain_tuning.md):

- convergence: least-squares fit ``e_n = c + a exp(-n / tau)`` (n = 0 for the first stride,
  ``a, c >= 0``; the Fig. S4 model), and "strides to steady state" ``n_ss = 3 tau``: the stride
  at which the fitted excess over the steady state ``c`` is ``exp(-3)`` = 5 % of its initial
  value ``a``. A fit with ``a <= min_excess_ratio c`` (no decay the learning produced) has no
  convergence (``inf``); a run whose last quarter is above ``divergence_ratio`` times its first
  stride (or non-finite) diverged;
- search: ``K_l`` from ``kl_start`` times ``kl_factor`` until ``n_ss <= target_strides``, then
  ``bisection_steps`` geometric bisections; the result is the smallest gain tested that meets
  the target (``n_ss`` falls with ``K_l``: a larger gain converges faster but feeds more of the
  stride-to-stride noise into the learned trajectory, so the smallest sufficient gain is kept).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy import optimize as spo
from scipy import signal as sps

Trace = np.ndarray | Sequence[np.ndarray]


def _highpass(x: np.ndarray, dt_s: float, cutoff_hz: float) -> np.ndarray:
    nyquist = 0.5 / dt_s
    if not 0.0 < cutoff_hz < nyquist:
        raise ValueError(f'cutoff_hz must be in (0, {nyquist}), got {cutoff_hz!r}')
    sos = sps.butter(2, cutoff_hz / nyquist, btype='highpass', output='sos')
    return sps.sosfiltfilt(sos, x, padlen=min(x.size - 1, 3 * (2 * len(sos) + 1)))


def oscillation_energy(error_nm: np.ndarray, dt_s: float, cutoff_hz: float = 10.0) -> float:
    """Energy of one stance segment of torque error above ``cutoff_hz`` (ch. 6.2.6), N^2 m^2 s.

    ``int |X(f)|**2 Ts**2 df`` over the two-sided spectrum of the filtered signal, with
    ``df = 1 / (n Ts)``; by Parseval this equals ``Ts sum x_hp**2``.
    """
    x = np.asarray(error_nm, float)
    if x.size < 8:
        return 0.0
    if not np.all(np.isfinite(x)):
        return math.inf
    xf = np.fft.fft(_highpass(x, dt_s, cutoff_hz))
    esd = np.abs(xf) ** 2 * dt_s ** 2
    return float(np.sum(esd) / (x.size * dt_s))


def _segments(trace: Trace) -> list[np.ndarray]:
    if isinstance(trace, np.ndarray) and trace.ndim == 1:
        return [trace]
    return [np.asarray(s, float) for s in trace]


def oscillation_level(trace: Trace, dt_s: float, cutoff_hz: float = 10.0) -> float:
    """Mean stride-wise oscillation energy (ch. 6.2.6); one array counts as one segment."""
    segs = [s for s in _segments(trace) if s.size]
    if not segs:
        return 0.0
    return float(np.mean([oscillation_energy(s, dt_s, cutoff_hz) for s in segs]))


def oscillation_period_s(error_nm: np.ndarray, dt_s: float, cutoff_hz: float = 10.0) -> float:
    """Period of the largest spectral peak at or above ``cutoff_hz`` (parabolic interpolation)."""
    x = np.asarray(error_nm, float)
    x = x - np.mean(x)
    mag = np.abs(np.fft.rfft(x * np.hanning(x.size)))
    freqs = np.fft.rfftfreq(x.size, dt_s)
    band = np.flatnonzero(freqs >= cutoff_hz)
    if band.size == 0 or not np.any(mag[band] > 0.0):
        return math.nan
    k = int(band[np.argmax(mag[band])])
    offset = 0.0
    if 0 < k < mag.size - 1 and min(mag[k - 1], mag[k], mag[k + 1]) > 0.0:
        a, b, c = np.log(mag[k - 1]), np.log(mag[k]), np.log(mag[k + 1])
        denom = a - 2.0 * b + c
        offset = 0.5 * (a - c) / denom if denom != 0.0 else 0.0
    return float(1.0 / ((k + offset) * (freqs[1] - freqs[0])))


@dataclasses.dataclass(frozen=True)
class TuningParams:
    """Attributes:
        kp_start_rad_per_nm: first K_p tried (> 0; step 1 sets all gains to zero, so this is the
            first non-zero value).
        kp_factor: geometric raise of K_p in step 2.
        kp_max_rad_per_nm: give up above this K_p.
        oscillation_threshold_nm2_s: level (ch. 6.2.6) counted as significant oscillation.
        cutoff_hz: oscillation band edge, 10 Hz (ch. 6.2.6).
        bisection_steps: refinements of the onset gain.
        kp_ratio / td_ratio: Ziegler-Nichols PD rule, 0.8 and 1/8.
        pulley_stiffness_nm_per_rad: K_t estimate mapping T_d to damping injection
            (190 N m/rad at the ankle / R 2.90, ch. 4.2.1 and Table 4.4).
        fine_steps: multiplicative steps of the fine-tuning search, coarse to fine.
        max_runs: budget of ``run`` calls in total.
    """

    kp_start_rad_per_nm: float = 0.01
    kp_factor: float = 1.5
    kp_max_rad_per_nm: float = 10.0
    oscillation_threshold_nm2_s: float = 0.5
    cutoff_hz: float = 10.0
    bisection_steps: int = 4
    kp_ratio: float = 0.8
    td_ratio: float = 0.125
    pulley_stiffness_nm_per_rad: float = 190.0 / 2.90
    fine_steps: tuple[float, ...] = (1.25, 1.1)
    max_runs: int = 60

    def __post_init__(self) -> None:
        positive = ('kp_start_rad_per_nm', 'kp_max_rad_per_nm', 'oscillation_threshold_nm2_s',
                    'cutoff_hz', 'kp_ratio', 'td_ratio', 'pulley_stiffness_nm_per_rad')
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {value!r}')
        if not (math.isfinite(self.kp_factor) and self.kp_factor > 1.0):
            raise ValueError(f'kp_factor must be > 1, got {self.kp_factor!r}')
        if self.kp_start_rad_per_nm > self.kp_max_rad_per_nm:
            raise ValueError(f'kp_start_rad_per_nm {self.kp_start_rad_per_nm!r} > '
                             f'kp_max_rad_per_nm {self.kp_max_rad_per_nm!r}')
        if self.bisection_steps < 0 or self.max_runs < 1:
            raise ValueError(f'bisection_steps must be >= 0 and max_runs >= 1, got '
                             f'{self.bisection_steps!r}, {self.max_runs!r}')
        if not all(math.isfinite(f) and f > 1.0 for f in self.fine_steps):
            raise ValueError(f'fine_steps must all be > 1, got {self.fine_steps!r}')


@dataclasses.dataclass(frozen=True)
class Trial:
    """One call of ``run``."""

    stage: str  # 'raise', 'bisect', 'zn' or 'fine'
    kp_rad_per_nm: float
    kd_s: float
    oscillation_level_nm2_s: float
    rms_error_nm: float
    oscillating: bool  # level above the threshold (or a non-finite trace)


@dataclasses.dataclass(frozen=True)
class TuningResult:
    """Tuned gains, the intermediate Ziegler-Nichols estimate, and every trial."""

    kp_rad_per_nm: float
    kd_s: float
    ultimate_kp_rad_per_nm: float
    oscillation_period_s: float
    zn_kp_rad_per_nm: float
    zn_kd_s: float
    rms_error_nm: float
    oscillation_level_nm2_s: float
    trials: tuple[Trial, ...]


def _key(kp: float, kd: float) -> tuple[float, float]:
    return float(f'{kp:.12g}'), float(f'{kd:.12g}')


class TuningError(RuntimeError):
    """The procedure could not find an oscillation onset within the allowed gains/budget."""


def tune_pd(run: Callable[[float, float], Trace], dt_s: float,
            params: TuningParams | None = None) -> TuningResult:
    """Ch. 4.2.5 tuning of PD* (K_p, K_d); see the module docstring for the rules.

    Args:
        run: ``run(kp_rad_per_nm, kd_s)`` -> torque error trace(s), N m.
        dt_s: sample period of the traces.
        params: procedure settings.

    Raises:
        TuningError: no oscillation up to ``kp_max_rad_per_nm`` or the run budget is spent.
    """
    p = params or TuningParams()
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f'dt_s must be finite and > 0, got {dt_s!r}')
    trials: list[Trial] = []
    traces: dict[tuple[float, float], list[np.ndarray]] = {}

    cache: dict[tuple[float, float], Trial] = {}

    def evaluate(stage: str, kp: float, kd: float) -> Trial:
        key = _key(kp, kd)
        if key in cache:  # the coordinate search revisits points: do not rerun them
            return cache[key]
        if len(trials) >= p.max_runs:
            raise TuningError(f'run budget of {p.max_runs} experiments spent')
        segs = [s for s in _segments(run(kp, kd)) if s.size]
        flat = np.concatenate(segs) if segs else np.zeros(0)
        level = oscillation_level(segs, dt_s, p.cutoff_hz) if segs else 0.0
        rms = float(np.sqrt(np.mean(flat * flat))) if flat.size else math.nan
        if not (math.isfinite(level) and math.isfinite(rms)):
            level, rms = math.inf, math.inf
        trial = Trial(stage, kp, kd, level, rms, not level <= p.oscillation_threshold_nm2_s)
        trials.append(trial)
        traces[key] = segs
        cache[key] = trial
        return trial

    def quiet(trial: Trial) -> bool:
        return not trial.oscillating

    # step 2: raise K_p (K_d = 0) until significant oscillation
    kp_lo, kp_hi = 0.0, math.nan
    kp = p.kp_start_rad_per_nm
    while kp <= p.kp_max_rad_per_nm * (1.0 + 1e-12):
        if quiet(evaluate('raise', kp, 0.0)):
            kp_lo = kp
            kp *= p.kp_factor
        else:
            kp_hi = kp
            break
    if math.isnan(kp_hi):
        raise TuningError(f'no oscillation above {p.oscillation_threshold_nm2_s!r} N^2 m^2 s up '
                          f'to kp = {p.kp_max_rad_per_nm!r} rad/N m')
    for _ in range(p.bisection_steps):
        mid = math.sqrt(kp_lo * kp_hi) if kp_lo > 0.0 else 0.5 * kp_hi
        if quiet(evaluate('bisect', mid, 0.0)):
            kp_lo = mid
        else:
            kp_hi = mid
    # step 3: gain and period at the onset -> Ziegler-Nichols PD with damping injection
    onset = traces[_key(kp_hi, 0.0)]
    longest = max(onset, key=lambda s: s.size)
    period = oscillation_period_s(_highpass(longest, dt_s, p.cutoff_hz), dt_s, p.cutoff_hz)
    if not math.isfinite(period):
        raise TuningError(f'no oscillation period found at kp = {kp_hi!r}')
    zn_kp = p.kp_ratio * kp_hi
    zn_kd = zn_kp * p.td_ratio * period * p.pulley_stiffness_nm_per_rad
    best = evaluate('zn', zn_kp, zn_kd)

    def cost(trial: Trial) -> float:
        return trial.rms_error_nm if quiet(trial) else math.inf

    # step 4: fine tuning, coordinate search
    try:
        for factor in p.fine_steps:
            improved = True
            while improved:
                improved = False
                for dim, f in ((0, factor), (0, 1.0 / factor), (1, factor), (1, 1.0 / factor)):
                    kp_c = best.kp_rad_per_nm * (f if dim == 0 else 1.0)
                    kd_c = best.kd_s * (f if dim == 1 else 1.0)
                    cand = evaluate('fine', kp_c, kd_c)
                    if cost(cand) < cost(best):
                        best, improved = cand, True
                        break
    except TuningError:
        pass  # budget spent during fine tuning: keep the best so far
    return TuningResult(best.kp_rad_per_nm, best.kd_s, kp_hi, period, zn_kp, zn_kd,
                        best.rms_error_nm, best.oscillation_level_nm2_s, tuple(trials))


# ---------------------------------------------------------------------------------------------
# learning-gain step (ch. 4.2.5, L7)
@dataclasses.dataclass(frozen=True)
class LearningTuningParams:
    """Attributes:
        target_strides: strides to steady state wanted, 10 ("approximately 10 strides",
            ch. 4.2.5).
        time_constants: ``n_ss = time_constants * tau``; 3 (excess down to 5 %).
        kl_start_rad_per_nm: first K_l tried (> 0).
        kl_factor: geometric raise of K_l.
        kl_max_rad_per_nm: give up above this K_l.
        bisection_steps: geometric bisections between the last slow and the first fast gain.
        min_excess_ratio: fitted initial excess ``a`` at or below this fraction of the steady
            state ``c`` counts as no convergence (nothing learned).
        divergence_ratio: last-quarter mean above this times the first stride counts as
            divergence.
        max_runs: budget of ``run`` calls.
    """

    target_strides: float = 10.0
    time_constants: float = 3.0
    kl_start_rad_per_nm: float = 0.001
    kl_factor: float = 2.0
    kl_max_rad_per_nm: float = 1.0
    bisection_steps: int = 3
    min_excess_ratio: float = 0.05
    divergence_ratio: float = 1.2
    max_runs: int = 30

    def __post_init__(self) -> None:
        for name in ('target_strides', 'time_constants', 'kl_start_rad_per_nm',
                     'kl_max_rad_per_nm', 'divergence_ratio'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {value!r}')
        if not (math.isfinite(self.kl_factor) and self.kl_factor > 1.0):
            raise ValueError(f'kl_factor must be > 1, got {self.kl_factor!r}')
        if self.kl_start_rad_per_nm > self.kl_max_rad_per_nm:
            raise ValueError(f'kl_start_rad_per_nm {self.kl_start_rad_per_nm!r} > '
                             f'kl_max_rad_per_nm {self.kl_max_rad_per_nm!r}')
        if not (math.isfinite(self.min_excess_ratio) and self.min_excess_ratio >= 0.0):
            raise ValueError(f'min_excess_ratio must be >= 0, got {self.min_excess_ratio!r}')
        if self.bisection_steps < 0 or self.max_runs < 1:
            raise ValueError(f'bisection_steps must be >= 0 and max_runs >= 1, got '
                             f'{self.bisection_steps!r}, {self.max_runs!r}')


@dataclasses.dataclass(frozen=True)
class Convergence:
    """Exponential fit of a stride-wise error sequence (see the module docstring).

    ``steady_state_nm`` c, ``initial_excess_nm`` a, ``tau_strides``, ``r2`` of the fit,
    ``strides_to_steady_state`` ``time_constants * tau`` (``inf`` without a learned decay),
    ``diverged``.
    """

    steady_state_nm: float
    initial_excess_nm: float
    tau_strides: float
    r2: float
    strides_to_steady_state: float
    diverged: bool


def _exp(n: np.ndarray, c: float, a: float, tau: float) -> np.ndarray:
    return c + a * np.exp(-n / tau)


def fit_convergence(rmse_per_stride_nm: Sequence[float] | np.ndarray, time_constants: float = 3.0,
                    min_excess_ratio: float = 0.05, divergence_ratio: float = 1.2,
                    ) -> Convergence:
    """Fit ``e_n = c + a exp(-n / tau)`` (a, c >= 0) to stride-wise RMS errors from stride 0.

    Several starting time constants are tried and the least-squares best kept. Raises
    ValueError for fewer than 4 strides.
    """
    y = np.asarray(rmse_per_stride_nm, float)
    if y.size < 4:
        raise ValueError(f'need at least 4 strides to fit a convergence, got {y.size}')
    nan = math.nan
    if not np.all(np.isfinite(y)):
        return Convergence(nan, nan, nan, nan, math.inf, True)
    n = np.arange(y.size, dtype=float)
    q = max(1, y.size // 4)
    diverged = bool(y[-q:].mean() > divergence_ratio * y[0])
    c0 = float(max(y[-q:].mean(), 0.0))
    best: tuple[float, tuple[float, float, float]] | None = None
    for tau0 in (0.5, 2.0, y.size / 4.0, float(y.size)):
        p0 = (c0, max(float(y[0]) - c0, 1e-6), tau0)
        try:
            popt, _ = spo.curve_fit(_exp, n, y, p0=p0,
                                    bounds=([0.0, 0.0, 0.05], [np.inf, np.inf, 10.0 * y.size]),
                                    maxfev=5000)
        except (RuntimeError, ValueError):
            continue
        sse = float(np.sum((y - _exp(n, *popt)) ** 2))
        if best is None or sse < best[0]:
            best = (sse, (float(popt[0]), float(popt[1]), float(popt[2])))
    if best is None:
        return Convergence(nan, nan, nan, nan, math.inf, diverged)
    sse, (c, a, tau) = best
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - sse / ss_tot if ss_tot > 0.0 else nan
    learned = a > min_excess_ratio * c and not diverged
    return Convergence(c, a, tau, r2, time_constants * tau if learned else math.inf, diverged)


@dataclasses.dataclass(frozen=True)
class LearningTrial:
    """One call of ``run`` in :func:`tune_learning_gain`."""

    stage: str  # 'raise' or 'bisect'
    learning_gain_rad_per_nm: float
    convergence: Convergence
    mean_rmse_nm: float  # mean stride-wise RMS error of the run
    meets_target: bool


@dataclasses.dataclass(frozen=True)
class LearningTuningResult:
    """The chosen K_l, its convergence, and every trial."""

    learning_gain_rad_per_nm: float
    convergence: Convergence
    target_strides: float
    trials: tuple[LearningTrial, ...]


def tune_learning_gain(run: Callable[[float], Sequence[float]],
                       params: LearningTuningParams | None = None) -> LearningTuningResult:
    """Learning-gain step of ch. 4.2.5: the smallest K_l reaching steady state in ~10 strides.

    Args:
        run: ``run(K_l)`` -> stride-wise RMS torque error (N m) of consecutive strides from an
            empty learned trajectory (stride 0 unlearned).
        params: search settings (module docstring).

    Raises:
        TuningError: the learning diverged, or no gain up to ``kl_max_rad_per_nm`` (or within
            the run budget) reached steady state within ``target_strides``.
    """
    p = params or LearningTuningParams()
    trials: list[LearningTrial] = []

    def evaluate(stage: str, kl: float) -> LearningTrial:
        if len(trials) >= p.max_runs:
            raise TuningError(f'run budget of {p.max_runs} experiments spent')
        y = np.asarray(run(kl), float)
        conv = fit_convergence(y, p.time_constants, p.min_excess_ratio, p.divergence_ratio)
        trial = LearningTrial(stage, kl, conv,
                              float(np.mean(y)) if np.all(np.isfinite(y)) else math.inf,
                              not conv.diverged
                              and conv.strides_to_steady_state <= p.target_strides)
        trials.append(trial)
        return trial

    lo: LearningTrial | None = None
    hi: LearningTrial | None = None
    kl = p.kl_start_rad_per_nm
    while kl <= p.kl_max_rad_per_nm * (1.0 + 1e-12):
        t = evaluate('raise', kl)
        if t.convergence.diverged:
            raise TuningError(f'learning diverged at K_l = {kl!r} before reaching steady state '
                              f'within {p.target_strides!r} strides')
        if t.meets_target:
            hi = t
            break
        lo = t
        kl *= p.kl_factor
    if hi is None:
        raise TuningError(f'no K_l up to {p.kl_max_rad_per_nm!r} reached steady state within '
                          f'{p.target_strides!r} strides')
    if lo is not None:
        try:
            for _ in range(p.bisection_steps):
                mid = math.sqrt(lo.learning_gain_rad_per_nm * hi.learning_gain_rad_per_nm)
                t = evaluate('bisect', mid)
                if t.meets_target:
                    hi = t
                else:
                    lo = t
        except TuningError:
            pass  # budget spent: keep the smallest gain found that meets the target
    return LearningTuningResult(hi.learning_gain_rad_per_nm, hi.convergence, p.target_strides,
                                tuple(trials))
