# SPDX-License-Identifier: Apache-2.0
"""H3 NMM (thesis App. B, Table 4.2): muscle curves, integrator vs scipy solve_ivp, reflex."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from exo_high_level.core.nmm import (
    NMMParams,
    NMMProfile,
    force_length,
    force_velocity,
    force_velocity_printed,
    parallel_force,
    series_force,
)
from exo_high_level.core.types import HighLevelInput
from exo_high_level.core.walking import STANCE_END_PHASE, ankle_angle_rad, simulate_strides

P = NMMParams()
PERIOD_S = 1.1


def _inp(angle_rad: float, stance: bool = True) -> HighLevelInput:
    return HighLevelInput(0.1, PERIOD_S, 1, 0, False, stance, angle_rad, 0.0, 0.0, 0.0)


# --- reference model, written independently of the core: explicit ODE with inverted f_V -----

def _ref_fv_inverse(f: float) -> float:
    """v_ce for a force-velocity factor f, inverse of the Hill form in the module docstring."""
    a, vm, fm = P.fv_shape, P.v_max_m_s, P.fv_max
    if f < 1.0:
        return a * vm * (f - 1.0) / (a + f)
    f = min(f, fm - 1e-9)
    c0 = a * vm * (fm - 1.0)
    return c0 * (f - 1.0) / ((a + 1.0) * (fm - f))


def _ref_fse(l_se: float) -> float:
    d = max(l_se - P.l_se_slack_m, 0.0)
    return P.f_max_n * d * d / (P.u_max * P.l_se_slack_m) ** 2


def _ref_fpe(l_ce: float) -> float:
    d = l_ce - 1.5 * P.l_ce_opt_m
    quad = P.f_max_n * P.k_pe * d * d / P.l_ce_opt_m ** 2 if d > 0.0 else 0.0
    return P.k1_n_per_m * d + quad


def _ref_fl(l_ce: float) -> float:
    return math.exp(-((l_ce - P.l_ce_opt_m) / (P.fl_width * P.l_ce_opt_m)) ** 2)


def _ref_vce(l_ce: float, l_mtu: float, act: float) -> float:
    f = (_ref_fse(l_mtu - l_ce) - _ref_fpe(l_ce)) / (P.f_max_n * act * _ref_fl(l_ce))
    return _ref_fv_inverse(f)


def _l_mtu(t: float) -> float:
    return P.l_mtu_0_m - P.moment_arm_m * float(ankle_angle_rad(t / PERIOD_S))


def _act_prescribed(t: float) -> float:
    """A smooth activation burst over the stride (0.05 -> 0.9 -> 0.05)."""
    return 0.05 + 0.85 * math.exp(-0.5 * ((t - 0.4) / 0.12) ** 2)


# --- curves ---------------------------------------------------------------------------------

def test_force_length_is_one_at_optimum_and_1_over_e_at_width() -> None:
    assert force_length(P.l_ce_opt_m, P) == pytest.approx(1.0, abs=1e-15)
    for sign in (-1.0, 1.0):
        l_ce = P.l_ce_opt_m * (1.0 + sign * P.fl_width)
        assert force_length(l_ce, P) == pytest.approx(math.exp(-1.0), rel=1e-12)


def test_force_velocity_anchor_points_and_c1_at_rest() -> None:
    assert force_velocity(0.0, P) == pytest.approx(1.0, abs=1e-15)
    assert force_velocity(-P.v_max_m_s, P) == pytest.approx(0.0, abs=1e-15)
    assert force_velocity(1e6, P) == pytest.approx(P.fv_max, rel=1e-5)
    h = 1e-7
    left = (force_velocity(0.0, P) - force_velocity(-h, P)) / h
    right = (force_velocity(h, P) - force_velocity(0.0, P)) / h
    expected = (P.fv_shape + 1.0) / (P.fv_shape * P.v_max_m_s)  # d f_V / dv at 0
    assert left == pytest.approx(expected, rel=1e-5)
    assert right == pytest.approx(expected, rel=1e-5)
    v = np.linspace(-2.0 * P.v_max_m_s, 2.0 * P.v_max_m_s, 401)
    f = np.array([force_velocity(x, P) for x in v])
    assert np.all(np.diff(f) > 0.0)


def test_printed_force_velocity_is_discontinuous_at_rest() -> None:
    """The documented seed misprint: the printed eccentric branch is not 1 at v = 0."""
    a, vm, fm = P.fv_shape, P.v_max_m_s, P.fv_max
    printed_at_rest = (vm * a + fm * (a + 1.0) * (fm - 1.0)) / (vm * a)
    assert force_velocity_printed(0.0, P) == pytest.approx(printed_at_rest, rel=1e-12)
    assert abs(force_velocity_printed(0.0, P) - 1.0) > 10.0


def test_series_and_parallel_elasticity() -> None:
    assert series_force(P.l_se_slack_m - 0.01, P) == 0.0
    assert series_force(P.l_se_slack_m * (1.0 + P.u_max), P) == pytest.approx(P.f_max_n,
                                                                                rel=1e-12)
    assert parallel_force(1.5 * P.l_ce_opt_m - 0.01, P) == pytest.approx(-0.01 * P.k1_n_per_m)
    d = 0.01
    expected = P.k1_n_per_m * d + P.f_max_n * P.k_pe * d * d / P.l_ce_opt_m ** 2
    assert parallel_force(1.5 * P.l_ce_opt_m + d, P) == pytest.approx(expected, rel=1e-12)


def test_initial_state_is_isometric_equilibrium() -> None:
    nmm = NMMProfile(P, 0.002)
    nmm.start(P.l_mtu_0_m)
    assert nmm.act == pytest.approx(P.pre_act)
    f_ce = P.f_max_n * nmm.act * force_length(nmm.l_ce_m, P) + parallel_force(nmm.l_ce_m, P)
    assert nmm.force_n == pytest.approx(f_ce, rel=1e-9)
    assert nmm.force_n > 0.0


def test_activation_step_is_exact_for_constant_stimulation() -> None:
    nmm = NMMProfile(P, 0.002)
    nmm.act = 0.05
    stim = 0.8
    sol = solve_ivp(lambda t, a: (stim - a) * (stim / P.t_act_s + (1 - stim) / P.t_deact_s),
                    (0.0, 0.03), [0.05], rtol=1e-12, atol=1e-14)
    for _ in range(15):
        nmm.advance_activation(0.002, stim)
    assert nmm.act == pytest.approx(sol.y[0, -1], abs=1e-9)


def test_printed_activation_form_diverges_from_rest() -> None:
    """Seed misprint: with '- (1 - Stim)/t_d' a resting muscle activates itself."""
    nmm = NMMProfile(NMMParams(activation_form='printed'), 0.002)
    nmm.act = 0.1
    for _ in range(100):
        nmm.advance_activation(0.002, 0.05)
    assert nmm.act > 0.9
    std = NMMProfile(P, 0.002)
    std.act = 0.1
    for _ in range(100):
        std.advance_activation(0.002, 0.05)
    assert std.act == pytest.approx(0.05, abs=1e-3)


# --- contractile-element integrator vs solve_ivp -------------------------------------------

@pytest.fixture(scope='module')
def ce_reference() -> object:
    """Tight-tolerance Radau solution of l_ce over one gait cycle, prescribed activation."""
    l0 = NMMProfile(P, 0.002).equilibrium_l_ce_m(_l_mtu(0.0), _act_prescribed(0.0))
    return solve_ivp(lambda t, y: [_ref_vce(y[0], _l_mtu(t), _act_prescribed(t))],
                     (0.0, PERIOD_S), [l0], method='Radau', rtol=1e-11, atol=1e-14,
                     dense_output=True)


def _run_ce(dt_s: float, integrator: str) -> tuple[np.ndarray, np.ndarray]:
    nmm = NMMProfile(NMMParams(integrator=integrator), dt_s)
    act0 = _act_prescribed(0.0)
    nmm.l_ce_m = nmm.equilibrium_l_ce_m(_l_mtu(0.0), act0)
    n = int(round(PERIOD_S / dt_s))
    t = np.arange(1, n + 1) * dt_s
    force = np.array([nmm.advance_contractile(dt_s, _l_mtu(tk), _act_prescribed(tk))
                      for tk in t])
    return t, force


@pytest.mark.parametrize(('dt_s', 'tol_n'), [(0.002, 0.5), (0.0005, 0.05)])
def test_contractile_integrator_matches_solve_ivp(ce_reference: object, dt_s: float,
                                                  tol_n: float) -> None:
    t, force = _run_ce(dt_s, 'bdf2')
    l_ref = ce_reference.sol(t)[0]
    f_ref = np.array([_ref_fse(_l_mtu(tk) - lk) for tk, lk in zip(t, l_ref)])
    assert f_ref.max() > 300.0  # the test exercises a real force burst
    assert np.max(np.abs(force - f_ref)) < tol_n


def test_bdf2_converges_at_second_order(ce_reference: object) -> None:
    errors = []
    for dt_s in (0.002, 0.001):
        t, force = _run_ce(dt_s, 'bdf2')
        l_ref = ce_reference.sol(t)[0]
        f_ref = np.array([_ref_fse(_l_mtu(tk) - lk) for tk, lk in zip(t, l_ref)])
        errors.append(np.max(np.abs(force - f_ref)))
    assert errors[0] / errors[1] > 2.5  # ~3-4 for second order (2 for first)


def test_backward_euler_option_is_first_order_and_less_accurate(ce_reference: object) -> None:
    t, force = _run_ce(0.002, 'euler')
    t2, force2 = _run_ce(0.002, 'bdf2')
    l_ref = ce_reference.sol(t)[0]
    f_ref = np.array([_ref_fse(_l_mtu(tk) - lk) for tk, lk in zip(t, l_ref)])
    assert np.max(np.abs(force - f_ref)) > np.max(np.abs(force2 - f_ref))


# --- closed loop (reflex with delay) vs a method-of-steps solve_ivp reference --------------

def _closed_loop_reference() -> tuple[np.ndarray, np.ndarray]:
    """DDE by the method of steps: on [kD, (k+1)D] the stimulation uses the dense solution of
    the previous interval (constant initial history)."""
    d = P.reflex_delay_s
    nmm = NMMProfile(P, 0.002)
    nmm.start(_l_mtu(0.0))
    f0 = nmm.force_n
    y0 = [nmm.l_ce_m, P.pre_act]
    prev = None
    ts, fs = [], []

    def stim_at(t: float) -> float:
        if prev is None:
            f_delayed = f0
        else:
            l_ce_d = float(prev.sol(t - d)[0])
            f_delayed = _ref_fse(_l_mtu(t - d) - l_ce_d)
        return min(1.0, max(0.0, P.prestim + P.reflex_gain_per_n * f_delayed))

    def rhs(t: float, y: np.ndarray) -> list[float]:
        stim = stim_at(t)
        act = y[1]
        return [_ref_vce(y[0], _l_mtu(t), act),
                (stim - act) * (stim / P.t_act_s + (1.0 - stim) / P.t_deact_s)]

    n_int = int(round(PERIOD_S / d))
    for k in range(n_int):
        t_eval = np.linspace(k * d, (k + 1) * d, 21)[1:]
        sol = solve_ivp(rhs, (k * d, (k + 1) * d), y0, method='Radau', rtol=1e-9, atol=1e-12,
                        dense_output=True, t_eval=t_eval)
        ts.append(sol.t)
        fs.append([_ref_fse(_l_mtu(tk) - lk) for tk, lk in zip(sol.t, sol.y[0])])
        y0 = sol.y[:, -1]
        prev = sol
    return np.concatenate(ts), np.concatenate(fs)


def test_closed_loop_reflex_matches_dde_reference() -> None:
    t_ref, f_ref = _closed_loop_reference()
    errors = []
    for dt_s, tol_n in ((0.002, 1.0), (0.0005, 0.1)):
        nmm = NMMProfile(P, dt_s)
        n = int(round(PERIOD_S / dt_s))
        forces = np.empty(n + 1)
        for k in range(n + 1):
            nmm.step(dt_s, _inp(float(ankle_angle_rad(k * dt_s / PERIOD_S))))
            forces[k] = nmm.force_n
        # sample k is at time k dt (sample 0 only starts the muscle at its equilibrium)
        f_core = np.interp(t_ref, np.arange(n + 1) * dt_s, forces)
        assert f_ref.max() > 300.0
        errors.append(np.max(np.abs(f_core - f_ref)))
        assert errors[-1] < tol_n, dt_s
    assert errors[0] / errors[1] > 8.0  # second order: 16 for a 4x smaller step


def test_reflex_delay_line_and_threshold() -> None:
    """Stim_k = clip(PreStim + K_R F(t_k - dt/2 - D_R)), the delayed force at mid-step taken as
    the mean of the samples N and N+1 back (N = D_R / dt = 10 at 500 Hz)."""
    dt = 0.002
    nmm = NMMProfile(P, dt)
    assert nmm.delay_samples == 10
    forces, stims = [], []
    for k in range(60):
        nmm.step(dt, _inp(-0.004 * k))
        forces.append(nmm.force_n)
        stims.append(nmm.stim)
    for k in range(12, 60):
        delayed = 0.5 * (forces[k - 11] + forces[k - 10])
        assert stims[k] == pytest.approx(min(1.0, P.prestim + P.reflex_gain_per_n * delayed),
                                         rel=1e-12)
    big = NMMProfile(NMMParams(reflex_gain_per_n=0.1), dt)
    for _ in range(20):
        big.step(dt, _inp(-0.2))
    assert big.stim == pytest.approx(1.0)  # threshold at stim_max


def test_reflex_stance_only_option_uses_prestim_in_swing() -> None:
    nmm = NMMProfile(NMMParams(reflex_stance_only=True), 0.002)
    for _ in range(30):
        nmm.step(0.002, _inp(-0.1, stance=False))
    assert nmm.stim == pytest.approx(P.prestim)


def test_reflex_is_stance_only_by_default() -> None:
    """Default: Stim = PreStim in swing, the delayed force feedback again from heel strike."""
    assert P.reflex_stance_only
    dt = 0.002
    nmm = NMMProfile(P, dt)
    forces = []
    for _ in range(50):
        nmm.step(dt, _inp(0.0, stance=False))
        forces.append(nmm.force_n)
        assert nmm.stim == pytest.approx(P.prestim, abs=1e-15)
    nmm.step(dt, _inp(0.0, stance=True))  # heel strike: the reflex uses F(t - D_R) again
    delayed = 0.5 * (forces[-11] + forces[-10])
    assert delayed > 20.0
    assert nmm.stim == pytest.approx(P.prestim + P.reflex_gain_per_n * delayed, rel=1e-12)


# --- why the reflex must be off in swing (doc/generators.md, 'H3 NMM: the reflex in swing') --

def _ref_isometric_force(angle_rad: float, act: float) -> float:
    """F_mtu of the isometric (v_ce = 0) muscle at activation ``act``, independent of the core:
    F_max act f_L(l_ce) + F_pe(l_ce) = F_se(l_mtu - l_ce) solved with brentq."""
    l_mtu = P.l_mtu_0_m - P.moment_arm_m * angle_rad
    hi = l_mtu - P.l_se_slack_m

    def g(l_ce: float) -> float:
        return P.f_max_n * act * _ref_fl(l_ce) + _ref_fpe(l_ce) - _ref_fse(l_mtu - l_ce)

    l_ce = brentq(g, hi - 0.02, hi, xtol=1e-15)
    return _ref_fse(l_mtu - l_ce)


def _static_loop_gain(angle_rad: float, act: float) -> float:
    """K_R dF_iso/dAct: the reflex loop gain of the isometric muscle (central difference)."""
    h = 1e-6
    slope = (_ref_isometric_force(angle_rad, act + h)
             - _ref_isometric_force(angle_rad, act - h)) / (2.0 * h)
    return P.reflex_gain_per_n * slope


def test_reflex_loop_gain_exceeds_one_near_neutral() -> None:
    """With the seed's parameters the positive force feedback is unstable at the heel-strike
    ankle angle (theta_e ~ 0): a reflex left on saturates the isometric muscle."""
    assert _static_loop_gain(0.0, P.pre_act) == pytest.approx(1.38, abs=0.01)
    assert _static_loop_gain(0.10, P.pre_act) > 1.0
    assert _static_loop_gain(0.20, P.pre_act) < 1.0


def test_swing_at_neutral_saturates_the_always_on_reflex_but_not_the_stance_reflex() -> None:
    """A swing held at theta_e = 0 for 0.8 s, then heel strike: the stance-only reflex
    enters stance at the PreAct isometric equilibrium (output K_nmm (F + tau_o) ~ 0.9 N m),
    the always-on reflex at full stimulation (~31 N m; from rest it saturates in about 0.5 s,
    and on a walking ankle it never comes to rest: Act stays above 0.2 through swing)."""
    dt = 0.002
    out = {}
    for stance_only in (True, False):
        nmm = NMMProfile(NMMParams(reflex_stance_only=stance_only), dt)
        for _ in range(400):
            nmm.step(dt, _inp(0.0, stance=False))
        act_swing, stim_swing = nmm.act, nmm.stim  # at the end of swing
        out[stance_only] = (nmm.step(dt, _inp(0.0, stance=True)), stim_swing, act_swing)
    f_rest = _ref_isometric_force(0.0, P.pre_act)
    tau_rest = P.gain_nm_per_n * (f_rest + P.offset_n)
    assert out[True][0] == pytest.approx(tau_rest, abs=0.05)
    assert out[True][2] == pytest.approx(P.pre_act, abs=1e-3)
    f_sat = _ref_isometric_force(0.0, P.stim_max)
    assert out[False][1] == pytest.approx(P.stim_max)
    assert out[False][2] > 0.99
    assert out[False][0] == pytest.approx(P.gain_nm_per_n * (f_sat + P.offset_n), rel=0.02)
    assert out[False][0] > 25.0


def test_template_gait_desired_torque_starts_near_zero_at_heel_strike() -> None:
    """On the walking template (heel strike at theta_e = 0, stance = first 65 %), the default
    NMM enters stance near zero and rises to a push-off peak (thesis Fig. 4.10); with the
    reflex left on in swing it enters every stance near its saturated value."""
    dt = 0.002
    rng = np.random.default_rng(0)
    peak_pct = {}
    for stance_only in (True, False):
        t, _, tau = simulate_strides(NMMProfile(NMMParams(reflex_stance_only=stance_only), dt),
                                     PERIOD_S, dt, 3, rng)
        stance = t < STANCE_END_PHASE * PERIOD_S
        first = t < 0.05 * PERIOD_S
        peak = tau[stance].max()
        peak_pct[stance_only] = 100.0 * t[np.argmax(np.where(stance, tau, -1.0))] / PERIOD_S
        if stance_only:
            assert tau[first].max() < 0.05 * peak
        else:
            assert tau[0] > 0.4 * peak
        assert peak > 30.0
    assert 35.0 < peak_pct[True] < 55.0


def test_output_conditioning_offset_gain_and_filter_steady_state() -> None:
    """At rest with a constant angle the output settles to K_nmm (F_mtu + tau_o), >= 0."""
    nmm = NMMProfile(NMMParams(reflex_gain_per_n=0.0), 0.002)
    tau = 0.0
    for _ in range(2000):
        tau = nmm.step(0.002, _inp(-0.05))
    expected = max(0.0, P.gain_nm_per_n * (nmm.force_n + P.offset_n))
    assert tau == pytest.approx(expected, rel=1e-6, abs=1e-9)


def test_nonfinite_angle_gives_zero_and_keeps_state() -> None:
    nmm = NMMProfile(P, 0.002)
    nmm.step(0.002, _inp(0.0))
    l_ce = nmm.l_ce_m
    assert nmm.step(0.002, _inp(math.nan)) == 0.0
    assert nmm.l_ce_m == pytest.approx(l_ce)


def test_reset_restores_initial_state() -> None:
    nmm = NMMProfile(P, 0.002)
    first = [nmm.step(0.002, _inp(-0.01 * k)) for k in range(50)]
    nmm.reset()
    again = [nmm.step(0.002, _inp(-0.01 * k)) for k in range(50)]
    np.testing.assert_allclose(again, first, rtol=0, atol=1e-12)


@pytest.mark.parametrize('bad', [
    {'reflex_gain_per_n': -1.0}, {'fv_max': 1.0}, {'stim_min': 0.6, 'stim_max': 0.5},
    {'l_mtu_0_m': 0.2}, {'activation_form': 'x'}, {'integrator': 'rk4'}, {'filter_order': 0},
    {'f_max_n': math.nan}, {'k1_n_per_m': 0.0},
])
def test_invalid_parameters_raise(bad: dict) -> None:
    with pytest.raises(ValueError):
        NMMParams(**bad)
