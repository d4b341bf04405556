# SPDX-License-Identifier: Apache-2.0
"""Learning-gain step of ch. 4.2.5 (tune_learning_gain) and its exponential convergence fit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo_low_level.core.tuning import (
    LearningTuningParams,
    TuningError,
    fit_convergence,
    tune_learning_gain,
)

N = 40


def _exp(c: float, a: float, tau: float, n: int = N) -> np.ndarray:
    return c + a * np.exp(-np.arange(n) / tau)


def test_fit_recovers_a_noise_free_exponential() -> None:
    conv = fit_convergence(_exp(2.0, 6.0, 4.0))
    assert conv.steady_state_nm == pytest.approx(2.0, rel=1e-6)
    assert conv.initial_excess_nm == pytest.approx(6.0, rel=1e-6)
    assert conv.tau_strides == pytest.approx(4.0, rel=1e-6)
    assert conv.strides_to_steady_state == pytest.approx(12.0, rel=1e-6)
    assert conv.r2 == pytest.approx(1.0, abs=1e-9)
    assert not conv.diverged
    # 3 tau is where the excess is exp(-3) ~ 5 % of its initial value
    assert fit_convergence(_exp(2.0, 6.0, 4.0), time_constants=1.0).strides_to_steady_state \
        == pytest.approx(4.0, rel=1e-6)


def test_fit_with_stride_noise_is_close() -> None:
    rng = np.random.default_rng(3)
    y = _exp(3.0, 9.0, 5.0, 60) + rng.normal(0.0, 0.3, 60)
    conv = fit_convergence(y)
    assert conv.tau_strides == pytest.approx(5.0, rel=0.2)
    assert conv.steady_state_nm == pytest.approx(3.0, abs=0.2)


def test_fit_without_decay_or_growing_has_no_convergence() -> None:
    flat = fit_convergence(np.full(N, 4.0))
    assert math.isinf(flat.strides_to_steady_state) and not flat.diverged
    growing = fit_convergence(1.0 + 0.2 * np.arange(N))
    assert growing.diverged and math.isinf(growing.strides_to_steady_state)
    bad = fit_convergence(np.r_[np.ones(10), np.inf, np.ones(10)])
    assert bad.diverged
    with pytest.raises(ValueError, match='at least 4'):
        fit_convergence([1.0, 2.0, 3.0])


def _ilc(gain_nm_per_rad: float):
    """First-order ILC: the excess error contracts by |1 - K_l g| per stride (grows if > 1)."""
    calls = []

    def run(kl: float) -> np.ndarray:
        calls.append(kl)
        return 2.0 + 8.0 * abs(1.0 - kl * gain_nm_per_rad) ** np.arange(N)
    return run, calls


def test_tune_finds_the_smallest_gain_reaching_ten_strides() -> None:
    g = 10.0  # N m of error per rad of learned position (closed-loop sensitivity)
    run, calls = _ilc(g)
    p = LearningTuningParams(kl_start_rad_per_nm=0.001, kl_factor=2.0, bisection_steps=4)
    res = tune_learning_gain(run, p)
    # closed form: tau = -1 / ln(1 - K g); 3 tau = 10 at K* = (1 - exp(-0.3)) / g
    k_star = (1.0 - math.exp(-0.3)) / g
    assert k_star * (1 - 1e-6) <= res.learning_gain_rad_per_nm <= k_star * 2.0 ** (1 / 16) * 1.0001
    assert res.convergence.strides_to_steady_state <= 10.0
    assert res.convergence.tau_strides == pytest.approx(
        -1.0 / math.log(1.0 - res.learning_gain_rad_per_nm * g), rel=1e-4)
    for t in res.trials:
        assert t.meets_target == (t.learning_gain_rad_per_nm >= res.learning_gain_rad_per_nm)
    assert len(calls) == len(res.trials)
    assert [t.stage for t in res.trials][-4:] == ['bisect'] * 4


def test_tune_target_changes_the_gain() -> None:
    run, _ = _ilc(10.0)
    fast = tune_learning_gain(run, LearningTuningParams(target_strides=5.0))
    slow = tune_learning_gain(run, LearningTuningParams(target_strides=20.0))
    assert fast.learning_gain_rad_per_nm > slow.learning_gain_rad_per_nm


def test_tune_refuses_divergence_and_unreachable_targets() -> None:
    run, _ = _ilc(1e4)  # 1 - K g < -1 at the first gain: diverges
    with pytest.raises(TuningError, match='diverged'):
        tune_learning_gain(run, LearningTuningParams(kl_start_rad_per_nm=0.001))
    with pytest.raises(TuningError, match='no K_l'):
        tune_learning_gain(lambda kl: np.full(N, 3.0), LearningTuningParams())
    with pytest.raises(TuningError, match='budget'):
        tune_learning_gain(lambda kl: np.full(N, 3.0), LearningTuningParams(max_runs=2))


@pytest.mark.parametrize('kwargs', [{'target_strides': 0.0}, {'kl_factor': 1.0},
                                    {'kl_start_rad_per_nm': 2.0, 'kl_max_rad_per_nm': 1.0},
                                    {'min_excess_ratio': -0.1}, {'bisection_steps': -1},
                                    {'time_constants': math.nan}])
def test_learning_params_validated(kwargs) -> None:
    with pytest.raises(ValueError):
        LearningTuningParams(**kwargs)
