# SPDX-License-Identifier: Apache-2.0
"""The stride learner: update law, variable stride lengths, divergence, and convergence on a
linear series-elastic plant written here."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo_low_level.core.learning import (
    FAULT_LEARNING_DIVERGED,
    StrideLearner,
    learning_diverged_count,
    ripple_rms,
)
from exo_low_level.core.registry import make_controller
from exo_low_level.core.types import LowLevelSample

DT = 0.002


def learner(**kw) -> StrideLearner:
    args = dict(gain=0.1, beta=1.0, mu=1.0, lookahead_samples=0, capacity=50, dt_s=DT,
                extend='hold', ripple_limit=math.inf)
    args.update(kw)
    return StrideLearner(**args)


def feed(lrn: StrideLearner, errors) -> None:
    for i, e in enumerate(errors):
        lrn.record(i, e)
    lrn.end_stride()


def test_fault_bit_matches_the_issue() -> None:
    assert FAULT_LEARNING_DIVERGED == 512


def test_update_law_beta_mu_against_hand_recursion() -> None:
    beta, mu, k = 0.8, 0.3, 0.05
    lrn = learner(gain=k, beta=beta, mu=mu)
    rng = np.random.default_rng(0)
    x = np.zeros(10)
    ef = np.zeros(10)
    for _ in range(6):
        e = rng.normal(0, 1, 10)
        feed(lrn, e)
        ef = (1 - mu) * ef + mu * e
        x = beta * x - k * ef
    np.testing.assert_allclose(lrn.values[:10], x, rtol=0, atol=1e-15)
    np.testing.assert_allclose(lrn.filtered_error[:10], ef, rtol=0, atol=1e-15)


def test_mu_zero_and_beta_zero_disable_learning() -> None:
    lrn = learner(mu=0.0)
    feed(lrn, [1.0, 2.0])
    np.testing.assert_allclose(lrn.values[:2], 0.0, atol=0)
    lrn = learner(beta=0.0)
    feed(lrn, [1.0, 2.0])
    feed(lrn, [3.0, -1.0])   # beta = 0: only the last stride's error remains
    np.testing.assert_allclose(lrn.values[:2], [-0.3, 0.1], atol=1e-15)


def test_shorter_stride_leaves_unseen_indices_untouched() -> None:
    lrn = learner(beta=0.5)
    feed(lrn, [1.0] * 8)
    before = lrn.values[:8].copy()
    feed(lrn, [2.0] * 5)                          # shorter stride: 5 stance samples
    np.testing.assert_allclose(lrn.values[:5], 0.5 * before[:5] - 0.2, atol=1e-15)
    np.testing.assert_allclose(lrn.values[5:8], before[5:8], atol=0)  # no update, no forgetting
    assert lrn.learned_length == 8


def test_longer_stride_holds_or_zeroes_past_the_learned_length() -> None:
    hold, zero = learner(lookahead_samples=2), learner(lookahead_samples=2, extend='zero')
    for lrn in (hold, zero):
        feed(lrn, [1.0, 2.0, 3.0])
    assert hold.learned_length == 3
    assert hold.lookahead(0) == pytest.approx(-0.3, abs=1e-15)
    assert hold.lookahead(5) == pytest.approx(-0.3, abs=1e-15)   # last value held
    assert zero.lookahead(0) == pytest.approx(-0.3, abs=1e-15)
    assert zero.lookahead(1) == pytest.approx(0.0, abs=0)        # past the end: zero
    # the longer stride then extends the learned length
    feed(hold, [1.0] * 6)
    assert hold.learned_length == 6
    assert hold.value(5) == pytest.approx(-0.1, abs=1e-15)


def test_samples_beyond_capacity_are_ignored() -> None:
    lrn = learner(capacity=10)
    feed(lrn, [1.0] * 15)
    assert lrn.learned_length == 10
    assert lrn.value(12) == pytest.approx(-0.1, abs=1e-15)


def test_out_of_order_and_repeated_samples_keep_the_last_error() -> None:
    lrn = learner()
    lrn.record(3, 1.0)
    lrn.record(1, 2.0)
    lrn.record(3, 5.0)
    lrn.end_stride()
    np.testing.assert_allclose(lrn.values[:4], [0.0, -0.2, 0.0, -0.5], atol=1e-15)
    assert lrn.learned_length == 4


def test_variable_stride_lengths_through_a_controller() -> None:
    ctrl = make_controller('lrn_pd', DT, lookahead_s=0.0, kp_rad_per_nm=0.0, kd_s=0.0)
    lengths = [300, 350, 280, 320]
    for stride, n in enumerate(lengths, start=1):
        ctrl.on_stride_start(stride)
        for i in range(n):
            ctrl.step(DT, LowLevelSample(i, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, True, stride, i))
    ctrl.on_stride_start(len(lengths) + 1)
    counts = np.array([sum(n > i for n in lengths) for i in range(360)])
    np.testing.assert_allclose(ctrl.learner.values[:360], -0.0077 * counts, atol=1e-15)
    assert ctrl.learner.learned_length == 350


def test_ripple_rms_closed_form() -> None:
    n = 500
    t = np.arange(n) * DT
    slow = 0.7 * t + 0.3 * np.sin(2 * np.pi * 2.0 * t)   # trend + 2 Hz, below the band
    fast = 0.01 * np.sin(2 * np.pi * 100.0 * t)          # 100 Hz, 50 whole periods
    assert ripple_rms(slow + fast, DT, 50.0) == pytest.approx(0.01 / math.sqrt(2), rel=0.02)
    assert ripple_rms(slow, DT, 50.0) < 1e-3
    assert ripple_rms(np.array([0.0, math.nan, 0.0, 0.0, 1.0]), DT, 50.0) == math.inf


def test_divergence_resets_with_fault() -> None:
    lrn = learner(ripple_limit=0.05, capacity=200)
    alternating = np.where(np.arange(200) % 2 == 0, 1.0, -1.0) * 0.2
    strides = 0
    while not lrn.diverged and strides < 20:
        feed(lrn, alternating)   # learned ripple grows by 0.02 rad per stride
        strides += 1
    assert lrn.diverged and lrn.diverged_count == 1
    assert strides == 3          # RMS 0.02, 0.04, 0.06 > 0.05
    np.testing.assert_allclose(lrn.values, 0.0, atol=0)
    assert lrn.learned_length == 0
    lrn.reset()
    assert not lrn.diverged and lrn.diverged_count == 1   # the count is history, kept


def test_smooth_large_trajectory_is_not_divergence() -> None:
    lrn = learner(ripple_limit=0.05, capacity=400, gain=0.0077)
    t = np.arange(350) * DT
    shape = 40.0 * np.sin(np.pi * t / 0.7) ** 2          # a torque-like error bump
    for _ in range(30):
        feed(lrn, -shape)
    assert np.max(lrn.values) > 5.0                       # far beyond the ripple limit ...
    assert not lrn.diverged                               # ... but smooth


def test_learning_diverged_count_helper() -> None:
    ctrl = make_controller('pd_dlrn', DT)
    assert learning_diverged_count(ctrl) == 0
    assert learning_diverged_count(make_controller('pd', DT)) == 0
    ctrl.learner.diverged_count = 2
    assert learning_diverged_count(ctrl) == 2


@pytest.mark.parametrize('kw', [dict(beta=1.5), dict(mu=-0.1), dict(gain=-1.0),
                                dict(lookahead_samples=50), dict(extend='linear'),
                                dict(capacity=0), dict(dt_s=0.0)])
def test_learner_rejects_bad_settings(kw) -> None:
    with pytest.raises(ValueError):
        learner(**kw)


# -- convergence on a linear plant --------------------------------------------------------------
# torque = K_t (theta_p - R theta_e), pulley velocity a first-order lag of delta / T (eq. 4.12 with
# the gear ratio cancelled), optionally delayed by ``delay_ticks`` loop samples (transport delay),
# the ankle moving through a stance of 0.7 s.
K_T = 190.0 / 2.90
R = 2.90
T_S = 0.250
TAU_M_S = 0.005
N_ST = 350
_t = np.arange(N_ST) * DT
DESIRED = np.where((_t > 0.1) & (_t < 0.6), 40.0 * np.sin(np.pi * (_t - 0.1) / 0.5) ** 2, 0.0)
ANKLE = 0.15 * np.sin(np.pi * _t / 0.7)
ANKLE_RATE = 0.15 * np.pi / 0.7 * np.cos(np.pi * _t / 0.7)


def run_linear_plant(ctrl, strides: int, stance_samples=None, delay_ticks: int = 0) -> np.ndarray:
    lag = 1.0 - math.exp(-DT / TAU_M_S)
    rms = []
    for n in range(strides):
        ctrl.on_stride_start(n)
        n_st = N_ST if stance_samples is None else stance_samples[n]
        theta, vel, sq = R * ANKLE[0], 0.0, 0.0
        queue = [0.0] * delay_ticks      # commanded pulley velocities not yet applied
        for i in range(n_st):
            tau = K_T * (theta - R * ANKLE[i])
            terms = ctrl.step(DT, LowLevelSample(i, tau, DESIRED[i], theta, vel, ANKLE[i],
                                                 ANKLE_RATE[i], True, n, i))
            sq += (tau - DESIRED[i]) ** 2
            queue.append(terms.total_rad() / T_S)
            vel += lag * (queue.pop(0) - vel)
            theta += vel * DT
        rms.append(math.sqrt(sq / n_st))
    return np.array(rms)


@pytest.mark.parametrize('cid', ['lrn', 'lrn_pd', 'pd_dlrn', 'lrn_only'])
def test_learning_converges_in_roughly_10_to_20_strides(cid: str) -> None:
    ctrl = make_controller(cid, DT)
    rms = run_linear_plant(ctrl, 25)
    pd_rms = run_linear_plant(make_controller('pd', DT), 1)[0]
    assert np.all(np.diff(rms) < 1e-9), rms                 # monotone, no ripple growth
    assert rms[20] < 0.3 * rms[0]
    assert rms[24] < 0.5 * pd_rms                           # learning beats PD* alone
    assert ctrl.diverged_count == 0
    if cid in ('lrn_pd', 'pd_dlrn'):
        # error down to 30 % of the first stride after about 10-20 strides
        k = int(np.argmax(rms <= 0.3 * rms[0]))
        assert 8 <= k <= 22, rms


def test_velocity_form_converges() -> None:
    ctrl = make_controller('lrn_velocity', DT)
    rms = run_linear_plant(ctrl, 25)
    assert np.all(np.diff(rms) < 1e-9)
    assert rms[24] < 0.3 * rms[0]


def test_convergence_with_variable_stride_lengths() -> None:
    rng = np.random.default_rng(11)
    lengths = rng.integers(300, N_ST + 1, size=25)
    ctrl = make_controller('pd_dlrn', DT)
    rms = run_linear_plant(ctrl, 25, lengths)
    assert rms[24] < 0.3 * rms[0]
    assert ctrl.learner.learned_length == int(lengths.max())
    assert ctrl.diverged_count == 0


def test_too_high_learning_gain_diverges_and_is_reset() -> None:
    ctrl = make_controller('pd_dlrn', DT, learning_gain_rad_per_nm=0.2)  # 13 x K_l,opt
    rms = run_linear_plant(ctrl, 30)
    assert ctrl.diverged_count >= 1
    first = run_linear_plant(make_controller('pd', DT), 1)[0]
    # after the reset the next stride runs on PD* alone again: the same error as stride 0
    k = int(np.argmax(np.isclose(rms[1:], first, rtol=1e-9))) + 1
    assert k > 1 and rms[k] == pytest.approx(first, rel=1e-9)
    assert np.max(rms) < 10.0 * first          # reset before the ripple ran away


def test_printed_eq_5_6_builds_ripple_that_d_and_q_prevent() -> None:
    """With a 6 ms transport delay, eq. 5.6 at K_l,opt = 1 / K_t first converges and then grows
    (phase lag past 90 degrees above a few Hz); with D = 22 ms and a 20 Hz Q filter it converges
    and stays converged (doc/lrn_only_filter.md)."""
    kl = 1.0 / K_T
    plain = make_controller('lrn_only', DT, learning_gain_rad_per_nm=kl, ripple_limit_rad=100.0)
    rms_plain = run_linear_plant(plain, 120, delay_ticks=3)
    filt = make_controller('lrn_only', DT, learning_gain_rad_per_nm=kl, ripple_limit_rad=100.0,
                           lookahead_s=0.022, q_cutoff_hz=20.0)
    rms_filt = run_linear_plant(filt, 120, delay_ticks=3)
    assert rms_plain.min() < 0.1 * rms_plain[0]                  # it does learn at first ...
    assert rms_plain[-1] > 3.0 * rms_plain.min()                 # ... then diverges slowly
    assert rms_filt[-1] < 0.01 * rms_filt[0]                     # 40 N m -> 0.15 N m
    assert rms_filt[-20:].max() < 1.05 * rms_filt[40:].min()     # and stays there
    assert rms_filt[-1] < 0.05 * rms_plain[-1]
    ripple = [ripple_rms(c.learner.values[:c.learner.learned_length], DT, 50.0)
              for c in (plain, filt)]
    assert ripple[1] < 0.1 * ripple[0]
