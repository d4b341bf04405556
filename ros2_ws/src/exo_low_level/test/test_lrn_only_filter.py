# SPDX-License-Identifier: Apache-2.0
"""Optional look-ahead D and zero-phase Q filter of the eq. 5.6 controller (``lrn_only``).

References: the eq. 5.6 / 4.22-4.23 recursions written out here, the closed-form magnitude
``1 / (1 + (tan(pi f dt) / tan(pi f_c dt))**4)`` of a digital (bilinear) order-2 Butterworth run
forward and backward. The closed-loop check on a linear series-elastic plant with a transport
delay is in test_learning.py (``test_printed_eq_5_6_builds_ripple_that_d_and_q_prevent``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo_low_level.core.controllers import LearningOnly, LrnOnlyParams
from exo_low_level.core.learning import (
    Q_FILTER_ORDER,
    StrideLearner,
    q_filter_sos,
    zero_phase_lowpass,
)
from exo_low_level.core.registry import make_controller, param_specs
from exo_low_level.core.types import LowLevelSample

DT = 0.002
TOL = 1e-12


def smp(tau: float = 0.0, tau_des: float = 0.0, theta_p: float = 0.0, stride: int = 1,
        i: int = 0) -> LowLevelSample:
    return LowLevelSample(0, tau, tau_des, theta_p, 0.0, 0.0, 0.0, True, stride, i)


def run_stride(ctrl, stride: int, errors) -> list[float]:
    out = []
    for i, e in enumerate(errors):
        out.append(ctrl.step(DT, smp(tau=float(e), stride=stride, i=i)).learned_rad)
    return out


def butterworth_squared(f_hz: float, fc_hz: float) -> float:
    """|H|^2 of the bilinear order-2 Butterworth (the forward-backward magnitude)."""
    w = math.tan(math.pi * f_hz * DT) / math.tan(math.pi * fc_hz * DT)
    return 1.0 / (1.0 + w ** (2 * Q_FILTER_ORDER))


def projection(x: np.ndarray, f_hz: float) -> complex:
    """Complex amplitude of the f_hz component of x (x sampled at DT, whole periods)."""
    t = np.arange(x.size) * DT
    return complex(2.0 * np.mean(x * np.exp(-2j * np.pi * f_hz * t)))


# -- defaults are the printed eq. 5.6 ---------------------------------------------------------
def test_defaults_are_off_and_published() -> None:
    p = LrnOnlyParams()
    assert p.lookahead_s == pytest.approx(0.0, abs=0.0)
    assert p.q_cutoff_hz == pytest.approx(0.0, abs=0.0)
    specs = {name: (default, lo, hi) for name, default, lo, hi, _ in param_specs('lrn_only')}
    assert specs['lookahead_s'] == pytest.approx((0.0, 0.0, 1.0))
    assert specs['q_cutoff_hz'][0] == pytest.approx(0.0, abs=0.0)
    assert specs['q_cutoff_hz'][2] < 0.5 / DT      # every value of the range works at 500 Hz
    ctrl = make_controller('lrn_only', DT)
    assert ctrl.learner.lookahead_samples == 0 and ctrl.learner.q_cutoff_hz == 0.0


def test_default_is_eq_5_6_over_strides() -> None:
    rng = np.random.default_rng(3)
    kl = 0.012
    ctrl = make_controller('lrn_only', DT, learning_gain_rad_per_nm=kl, ripple_limit_rad=100.0)
    x = np.zeros(40)                                   # theta_p,des(i, n), eq. 5.6
    for n in range(1, 7):
        errors = rng.normal(0.0, 2.0, 40)
        out = run_stride(ctrl, n, errors)
        np.testing.assert_allclose(out, x, atol=TOL)   # delta = theta_des(i, n) - theta_p (0)
        x = x - kl * errors
        ctrl.on_stride_start(n + 1)
    np.testing.assert_allclose(ctrl.learner.values[:40], x, atol=TOL)


# -- look-ahead D -------------------------------------------------------------------------------
def test_lookahead_reads_i_plus_d_as_eq_4_23() -> None:
    kl = 0.01
    ctrl = make_controller('lrn_only', DT, learning_gain_rad_per_nm=kl, lookahead_s=0.022)
    assert ctrl.learner.lookahead_samples == 11
    errors = np.linspace(-3.0, 5.0, 30)
    run_stride(ctrl, 1, errors)
    ctrl.on_stride_start(2)
    x = -kl * errors
    for i in (0, 5, 18):
        t = ctrl.step(DT, smp(theta_p=0.01, stride=2, i=i))
        assert t.learned_rad == pytest.approx(x[i + 11] - 0.01, abs=TOL)
    # past the learned length the last learned position is held ('hold')
    t = ctrl.step(DT, smp(theta_p=0.0, stride=2, i=25))
    assert t.learned_rad == pytest.approx(x[-1], abs=TOL)


# -- Q filter ------------------------------------------------------------------------------------
@pytest.mark.parametrize('f_hz', [2.0, 10.0, 20.0, 40.0, 60.0])
def test_q_filter_magnitude_is_butterworth_squared_and_phase_zero(f_hz: float) -> None:
    fc = 20.0
    n = 1000                                            # 2 s: whole periods of every f_hz
    t = np.arange(n) * DT
    x = np.cos(2 * np.pi * f_hz * t + 0.3)
    y = zero_phase_lowpass(x, DT, fc)
    mid = slice(250, 750)                               # 1 s away from the ends
    ratio = projection(y[mid], f_hz) / projection(x[mid], f_hz)
    expected = butterworth_squared(f_hz, fc)
    assert abs(ratio) == pytest.approx(expected, rel=2e-3, abs=2e-4)
    if expected > 0.05:
        assert abs(np.angle(ratio)) < 1e-3              # zero phase


def test_q_filter_keeps_a_constant_and_a_ramp_away_from_the_ends() -> None:
    np.testing.assert_allclose(zero_phase_lowpass(np.full(300, 0.37), DT, 15.0), 0.37, atol=1e-12)
    x = 0.2 + 0.5 * np.arange(300) * DT                  # a learned position ramp
    y = zero_phase_lowpass(x, DT, 15.0)
    np.testing.assert_allclose(y[60:240], x[60:240], atol=1e-6)
    # the ends are extended by their values (what 'hold' reads past the end): rounded, bounded
    assert x[0] - 1e-12 <= y[0] < x[10] and x[-10] < y[-1] <= x[-1] + 1e-12
    # an array shorter than the edge extension is still filtered
    assert np.all(np.isfinite(zero_phase_lowpass(x[:5], DT, 15.0)))


def test_q_filter_applied_to_the_learned_trajectory_between_strides() -> None:
    kl, fc = 0.01, 20.0
    ctrl = make_controller('lrn_only', DT, learning_gain_rad_per_nm=kl, q_cutoff_hz=fc,
                           ripple_limit_rad=100.0)
    t = np.arange(500) * DT
    errors = 2.0 * np.sin(2 * np.pi * 2.0 * t) + 1.0 * np.sin(2 * np.pi * 60.0 * t)
    run_stride(ctrl, 1, errors)
    ctrl.on_stride_start(2)
    x = ctrl.learner.values[:500]
    mid = slice(125, 375)
    a2 = abs(projection(x[mid], 2.0)) / (2.0 * kl)
    a60 = abs(projection(x[mid], 60.0)) / (1.0 * kl)
    assert a2 == pytest.approx(butterworth_squared(2.0, fc), rel=5e-3)
    assert a60 == pytest.approx(butterworth_squared(60.0, fc), rel=0.05, abs=1e-3)
    # the controller reads the filtered trajectory
    out = ctrl.step(DT, smp(stride=2, i=200)).learned_rad
    assert out == pytest.approx(x[200], abs=TOL)


def test_q_filter_off_is_bit_identical_to_no_filter() -> None:
    rng = np.random.default_rng(8)
    a = StrideLearner(0.02, 1.0, 1.0, 0, 100, DT)
    b = StrideLearner(0.02, 1.0, 1.0, 0, 100, DT, q_cutoff_hz=0.0)
    for _ in range(5):
        e = rng.normal(size=80)
        for lrn in (a, b):
            for i, v in enumerate(e):
                lrn.record(i, v)
            lrn.end_stride()
    np.testing.assert_array_equal(a.values, b.values)


@pytest.mark.parametrize('bad', [-1.0, 250.0, 400.0, math.nan, math.inf])
def test_bad_cutoff_is_refused_with_its_value(bad: float) -> None:
    with pytest.raises(ValueError, match='cut-off'):
        q_filter_sos(bad, DT)
    with pytest.raises(ValueError):
        StrideLearner(0.01, 1.0, 1.0, 0, 100, DT, q_cutoff_hz=bad)


def test_registry_refuses_out_of_range_values() -> None:
    with pytest.raises(ValueError, match='q_cutoff_hz'):
        make_controller('lrn_only', DT, q_cutoff_hz=-5.0)
    with pytest.raises(ValueError, match='q_cutoff_hz'):
        LrnOnlyParams(q_cutoff_hz=500.0)
    with pytest.raises(ValueError, match='lookahead_s'):
        make_controller('lrn_only', DT, lookahead_s=-0.01)
    with pytest.raises(ValueError, match='lookahead_s'):
        make_controller('lrn_only', DT, lookahead_s=0.9, buffer_s=0.5)   # beyond the buffer
    # a cut-off in range at 500 Hz but above the Nyquist rate of a slower loop
    with pytest.raises(ValueError, match='Nyquist'):
        LearningOnly(LrnOnlyParams(q_cutoff_hz=150.0), 0.005)
