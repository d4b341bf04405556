# SPDX-License-Identifier: Apache-2.0
"""Stiffness in the safety-stop region and the sampled loop (doc/arm_controller.md, 'Energy
injection in TS-SR').

Eqs. 3.4-3.5 give a short weighted error ``delta x = Delta x + (1 - w)(x_des - x_i)`` inside TS-SR
when the arm lies between ``x_i`` and ``x_des``; the printed ``k_p(delta x)`` is then up to its
peak ``4 k_1 / 27``, and the modifier (eq. 3.6) pulls it back with ``||Mod|| ~ |x_des| |grad w|``
of about 100: a potential well far narrower than one sample of motion. ``stop_stiffness_form=
'capped'`` keeps ``k_p <= k_p(a_r) = p`` in S-SR (the premise of eq. 3.38).

References: the printed law itself (identical where its premise holds), finite differences of
the controller's own storage (the stiffness term is minus its gradient, the reference makes it
decay at ``alpha k_p^2 ||delta x||^2``: the continuous-time identity behind eq. 3.32), the closed
form of the energy bound, and an exactly integrated point mass under a zero-order hold.
The models are test-local (a point mass: x = q, J = I), independent of the plant package.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq, minimize_scalar

from exo_low_level.arm import regions
from exo_low_level.arm.controller import (
    ArmControllerParams,
    EngineerSettings,
    RegionController,
    TherapistSettings,
)
from exo_low_level.arm.regions import Region
from exo_low_level.arm.trajectory import CircleTrajectory, QuinticLine

MASS_KG = 0.3   # assumed; the order of the simulated planar arm's end-effector inertia


class PointMass:
    """x = q, J = I, M = m I, no gravity: Y = ddq_r, theta = [m]."""

    n_params = 1

    def __init__(self, n: int) -> None:
        self.n_joints = self.n_task = n

    def forward_kinematics(self, q):
        return np.array(q, float)

    def jacobian(self, q):
        return np.eye(self.n_joints)

    def regressor(self, q, dq, dq_r, ddq_r):
        return np.asarray(ddq_r, float)[:, None]


def _sim3d_controller(form: str, **eng) -> RegionController:
    """Ch. 3.5.1 settings (a_r = 0.261 m, a_t = 0.271 m, x_i = 0) on a 3-D point mass."""
    eng.setdefault('theta_hat0', (MASS_KG,))
    params = ArmControllerParams(TherapistSettings(),
                                 EngineerSettings(stop_stiffness_form=form, **eng))
    return RegionController(PointMass(3), CircleTrajectory(), params)


def _planar_controller(form: str) -> RegionController:
    """The gains of exo_bringup's closed-loop passivity test (a_r = 0.1015 m, a_t = 0.1115 m)."""
    params = ArmControllerParams(
        TherapistSettings(a_h_m=0.02, k1_n_per_m=2000.0, a_per_m2=1000.0, p_n_per_m=0.1),
        EngineerSettings(ks_nm_s_per_rad=(2.0,), alpha=0.05, theta_hat0=(MASS_KG,),
                         x_i_m=(0.0, 0.0), torque_limit_nm=(1e3,), stop_stiffness_form=form))
    return RegionController(PointMass(2), QuinticLine(duration_s=10.0), params)


def _output(ctrl, q, dq, t_s):
    ctrl.reset()
    ctrl.time_s = ctrl.trajectory_time_s = t_s
    return ctrl.step(1e-3, np.asarray(q, float), np.asarray(dq, float),
                     np.zeros(ctrl.model.n_task))


def _between_x_i_and_x_des(ctrl, weighted_distance_m, t_s=4.0, tilt=0.0):
    """A point in TS-SR on the way from x_des towards x_i = 0 where eq. 3.4 gives
    ``||delta x|| = weighted_distance_m`` (untilted: ``delta x = (r - (1 - w)|x_des|) u``)."""
    x_des = ctrl.trajectory.evaluate(t_s)[0]
    u = -x_des / np.linalg.norm(x_des)
    if tilt:
        side = np.cross(u, [0.0, 0.0, 1.0]) if u.size == 3 else np.array([-u[1], u[0]])
        u = math.cos(tilt) * u + math.sin(tilt) * side / np.linalg.norm(side)
    def length(r):
        w = regions.weight(r, ctrl.a_r_m, ctrl.a_t_m)[0]
        return float(np.linalg.norm(r * u + (1.0 - w) * x_des))
    # ||delta x|| falls from a_r (w = 1) to a minimum and rises to ~|x_des| - a_t (w = 0);
    # take the crossing on the outer side, where w is falling
    lo = minimize_scalar(length, bounds=(ctrl.a_r_m, ctrl.a_t_m), method='bounded',
                         options={'xatol': 1e-12}).x
    assert length(lo) < weighted_distance_m < length(ctrl.a_t_m)
    r = brentq(lambda r: length(r) - weighted_distance_m, lo, ctrl.a_t_m, xtol=1e-15)
    return x_des + r * u


def _modifier(ctrl, q, t_s):
    """Mod = I - A (J = I) from eqs. 3.6-3.7, computed here from regions.weight."""
    x_des = ctrl.trajectory.evaluate(t_s)[0]
    dx = np.asarray(q) - x_des
    r = float(np.linalg.norm(dx))
    _, dw = regions.weight(r, ctrl.a_r_m, ctrl.a_t_m)
    return np.eye(dx.size) - np.outer(x_des, dw * dx / r)


def test_printed_law_gives_peak_stiffness_in_ts_sr_the_capped_one_p():
    """The defect and the fix at one state: delta x of length a_i inside TS-SR."""
    t_s = 4.0
    printed, capped = _sim3d_controller('printed'), _sim3d_controller('capped')
    q = _between_x_i_and_x_des(printed, printed.a_i_m, t_s)
    dq = np.array([0.05, -0.02, 0.1])
    out_p, out_c = _output(printed, q, dq, t_s), _output(capped, q, dq, t_s)
    assert out_p.region is Region.TS_SR and out_c.region is Region.TS_SR
    assert np.linalg.norm(out_p.weighted_error_m) == pytest.approx(printed.a_i_m, rel=1e-9)
    th = TherapistSettings()
    peak = 4.0 * th.k1_n_per_m / 27.0                     # max of eq. 3.17 (at a_i)
    assert out_p.stiffness_n_per_m == pytest.approx(peak, rel=1e-9)
    k_ar = regions.stiffness(capped.a_r_m, th.k1_n_per_m, th.a_per_m2, th.a_h_m)
    assert k_ar == pytest.approx(th.p_n_per_m, rel=1e-9)  # a_r is where k_p = p (eq. 3.17)
    assert out_c.stiffness_n_per_m == pytest.approx(k_ar, rel=1e-12)
    sv = np.linalg.svd(_modifier(capped, q, t_s), compute_uv=False)
    assert sv[0] > 50.0                                    # the modifier's gain, not its inverse
    # term a of eq. 3.3: -Mod^T k_p delta x, about 74 000 times smaller when capped
    np.testing.assert_allclose(np.linalg.norm(out_p.stiffness_term_nm)
                               / np.linalg.norm(out_c.stiffness_term_nm), peak / k_ar, rtol=1e-9)
    assert np.linalg.norm(out_c.stiffness_term_nm) <= k_ar * capped.a_i_m * sv[0] * (1 + 1e-9)
    p_ar = regions.pseudo_potential(capped.a_r_m, th.k1_n_per_m, th.a_per_m2, th.a_h_m)
    assert out_c.pseudo_potential_j == pytest.approx(
        p_ar - 0.5 * k_ar * (capped.a_r_m ** 2 - capped.a_i_m ** 2), rel=1e-12)
    # printed: P_t(a_i) = (8/27) P_t,sat (v = 1/3 at a_i), 29 J below saturation in S-SR
    p_sat = th.k1_n_per_m / (6.0 * th.a_per_m2)
    assert out_p.pseudo_potential_j == pytest.approx(8.0 / 27.0 * p_sat, rel=1e-9)


@settings(max_examples=80, deadline=None)
@given(direction=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(
           lambda v: np.linalg.norm(v) > 0.1),
       distance=st.floats(0.0, 0.4), t_s=st.floats(0.0, 12.0),
       dq=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3))
def test_capped_equals_printed_wherever_the_premise_holds(direction, distance, t_s, dq):
    """Outside S-SR, or in S-SR with ||delta x|| >= a_r, the two forms are the same law."""
    printed, capped = _sim3d_controller('printed'), _sim3d_controller('capped')
    x_des = printed.trajectory.evaluate(t_s)[0]
    q = x_des + distance * np.asarray(direction) / np.linalg.norm(direction)
    out_p, out_c = _output(printed, q, dq, t_s), _output(capped, q, dq, t_s)
    premise = (out_p.distance_m <= printed.a_r_m
               or np.linalg.norm(out_p.weighted_error_m) >= printed.a_r_m)
    if premise:
        np.testing.assert_allclose(out_c.joint_torque_nm, out_p.joint_torque_nm, rtol=1e-12,
                                   atol=1e-12)
        for name in ('stiffness_n_per_m', 'pseudo_potential_j', 'dissipation_w'):
            assert getattr(out_c, name) == pytest.approx(getattr(out_p, name), rel=1e-12,
                                                         abs=1e-15), name
    else:
        assert out_c.stiffness_n_per_m == pytest.approx(capped.params.therapist.p_n_per_m,
                                                        rel=1e-9)


@pytest.mark.parametrize('weighted, tilt', [(0.02, 0.0), (0.5, 0.0), (0.9, 0.0), (1.2, 0.0),
                                            (0.5, 0.3), (1.2, 0.3)])
def test_capped_law_is_passive_in_continuous_time(weighted, tilt):
    """Eqs. 3.32-3.33 for the capped law, by finite differences of its own storage P:
    term a of eq. 3.3 is -dP/dq, and along (dq_r, 1) P decays at alpha k_p^2 ||delta x||^2 (so
    V' = -W + s^T J^T f_h). ``weighted`` is ||delta x|| / a_r (< 1: capped, > 1: printed)."""
    t_s = 4.0
    ctrl = _sim3d_controller('capped', max_modifier_inverse_gain=1e6)   # no saturation
    q = _between_x_i_and_x_des(ctrl, weighted * ctrl.a_r_m, t_s, tilt)
    assert np.linalg.svd(_modifier(ctrl, q, t_s), compute_uv=False)[-1] > 1e-2
    dq = np.array([0.05, -0.02, 0.1])
    out = _output(ctrl, q, dq, t_s)
    assert out.region is Region.TS_SR

    def storage(qq, tt):
        return _output(ctrl, qq, dq, tt).pseudo_potential_j

    h = 1e-7   # P ~ 42 J: roundoff ~2e-8, truncation ~1e-8 (w'' ~ 1/h_t^2)
    grad = np.array([(storage(q + h * e, t_s) - storage(q - h * e, t_s)) / (2.0 * h)
                     for e in np.eye(3)])
    scale = np.linalg.norm(out.stiffness_term_nm)
    np.testing.assert_allclose(-grad, out.stiffness_term_nm, atol=1e-4 * scale + 1e-9)
    dq_r = dq - out.sliding_joint
    ht = 1e-7
    rate = (storage(q + ht * dq_r, t_s + ht) - storage(q - ht * dq_r, t_s - ht)) / (2.0 * ht)
    e = ctrl.params.engineer
    expected = -e.alpha * out.stiffness_n_per_m ** 2 * float(
        np.linalg.norm(out.weighted_error_m)) ** 2
    assert -expected == pytest.approx(out.dissipation_w - 50.0 * out.sliding_joint
                                     @ out.sliding_joint, rel=1e-9, abs=1e-15)
    assert rate == pytest.approx(expected, rel=1e-3, abs=1e-6)


def test_stop_stiffness_is_c1_at_a_r_and_the_gradient_of_its_potential():
    th = TherapistSettings()
    a_r = th.radii_m[1]
    args = (th.k1_n_per_m, th.a_per_m2, th.a_h_m, a_r)
    for r in (0.0, 0.3 * a_r, 0.99 * a_r, 1.2 * a_r):
        k, _ = regions.stop_stiffness(r, *args)
        h = 1e-5
        dp = (regions.stop_stiffness(r + h, *args)[1]
              - regions.stop_stiffness(max(r - h, 0.0), *args)[1]) / (r + h - max(r - h, 0.0))
        assert dp == pytest.approx(k * r, rel=1e-4, abs=1e-6)      # grad P = k_p delta x
    # at a_r: value and one-sided slopes meet (P is C1 there, its second derivative jumps)
    h = 1e-7
    p_ar = regions.stop_stiffness(a_r, *args)[1]
    left = (p_ar - regions.stop_stiffness(a_r - h, *args)[1]) / h
    right = (regions.stop_stiffness(a_r + h, *args)[1] - p_ar) / h
    assert left == pytest.approx(th.p_n_per_m * a_r, rel=1e-4)
    assert right == pytest.approx(th.p_n_per_m * a_r, rel=1e-4)
    lo, hi = (regions.stop_stiffness(a_r * (1 + s * 1e-10), *args) for s in (-1, 1))
    assert lo[0] == pytest.approx(hi[0], rel=1e-6) and lo[1] == pytest.approx(hi[1], rel=1e-12)
    # above a_r it is the printed stiffness and potential
    r = 1.1 * a_r
    assert regions.stop_stiffness(r, *args) == (
        regions.stiffness(r, *args[:3]), regions.pseudo_potential(r, *args[:3]))


@settings(max_examples=60, deadline=None)
@given(direction=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(
           lambda v: np.linalg.norm(v) > 0.1),
       distance=st.floats(0.2615, 1.0), t_s=st.floats(0.0, 12.0))
def test_stiffness_can_exchange_only_the_quantization_energy_in_s_sr(direction, distance, t_s):
    """Capped: P in [P_t(a_r) - p a_r^2 / 2, P_t,sat] in all of S-SR; P_t,sat - P_t(a_r) is
    p / (2 a (1 - v_r)) ~ p / (2 a) in closed form (v_r = exp[-a (a_r^2 - a_h^2)])."""
    ctrl = _sim3d_controller('capped')
    th = ctrl.params.therapist
    x_des = ctrl.trajectory.evaluate(t_s)[0]
    q = x_des + distance * np.asarray(direction) / np.linalg.norm(direction)
    out = _output(ctrl, q, np.zeros(3), t_s)
    assert out.region in (Region.TS_SR, Region.SS_SR)
    p_sat = th.k1_n_per_m / (6.0 * th.a_per_m2)
    p_ar = regions.pseudo_potential(ctrl.a_r_m, th.k1_n_per_m, th.a_per_m2, th.a_h_m)
    v_r = math.exp(-th.a_per_m2 * (ctrl.a_r_m ** 2 - th.a_h_m ** 2))
    assert p_sat - p_ar == pytest.approx(th.p_n_per_m / (2.0 * th.a_per_m2 * (1.0 - v_r)),
                                         rel=1e-6)
    assert p_ar - 0.5 * th.p_n_per_m * ctrl.a_r_m ** 2 * (1 + 1e-9) <= out.pseudo_potential_j
    assert out.pseudo_potential_j <= p_sat
    assert out.stiffness_n_per_m <= th.p_n_per_m * (1 + 1e-9)


def _zoh_point_mass(form: str, weighted_m: float, v0, duration_s=1.0, dt_s=1e-3):
    """Exactly integrated point mass under the held force of each 1 kHz sample (no human).
    Returns (max |balance error| / (V(0) + int W), max |force|)."""
    ctrl = _planar_controller(form)
    x = _between_x_i_and_x_des(ctrl, weighted_m, 0.0)
    v = np.asarray(v0, float)
    storage, dissipation, force = [], [], []
    for _ in range(int(round(duration_s / dt_s))):
        out = ctrl.step(dt_s, x, v, np.zeros(2))
        f = out.joint_torque_nm
        s = out.sliding_joint
        storage.append(0.5 * MASS_KG * float(s @ s) + out.pseudo_potential_j)   # eq. 3.33
        dissipation.append(out.dissipation_w)                                   # eq. 3.34
        force.append(float(np.max(np.abs(f))))
        x, v = x + v * dt_s + 0.5 * dt_s ** 2 * f / MASS_KG, v + dt_s * f / MASS_KG
    w = np.asarray(dissipation)
    e_w = np.concatenate([[0.0], np.cumsum(0.5 * dt_s * (w[1:] + w[:-1]))])
    v_t = np.asarray(storage)
    return float(np.max(np.abs(v_t - v_t[0] + e_w)) / (v_t[0] + e_w[-1])), max(force)


@pytest.mark.parametrize('weighted_m, v0', [(0.05, (0.0, 0.0)), (0.05, (-0.1, -0.1)),
                                            (0.02, (-0.1, -0.1)), (0.09, (0.0, 0.0))])
def test_sampled_loop_keeps_the_energy_balance_in_ts_sr(weighted_m, v0):
    """Started in TS-SR between x_i and x_des: the printed stiffness makes the 1 kHz loop
    inject energy (balance errors of 28-120 %, forces of 250-900 N); capped, the balance holds
    to 0.1 % and the force stays at the newton level."""
    err_c, f_c = _zoh_point_mass('capped', weighted_m, v0)
    assert err_c < 1e-3 and f_c < 5.0
    err_p, f_p = _zoh_point_mass('printed', weighted_m, v0)
    assert err_p > 0.2 and f_p > 200.0


def test_stop_stiffness_form_and_adaptation_step_are_validated():
    with pytest.raises(ValueError, match='stop_stiffness_form'):
        EngineerSettings(stop_stiffness_form='floored')
    with pytest.raises(ValueError, match='adaptation_step'):
        EngineerSettings(adaptation_step='implicit')


def test_semi_implicit_adaptation_step_uses_the_updated_estimate():
    """Same update as eq. 3.9's forward Euler step, applied before term c: the parameter
    storage of eq. 3.33 then changes by the model term's work minus dt^2 L (Y^T s)^2 / 2 instead
    of plus it (h = 1 here, so Y = term c / theta_hat)."""
    dq = np.array([0.05, -0.02, 0.1])
    outs, after = {}, {}
    for step in ('explicit', 'semi_implicit'):
        ctrl = _sim3d_controller('capped', adaptation_gain=(0.2,), adaptation_step=step)
        x_des = ctrl.trajectory.evaluate(4.0)[0]
        outs[step] = _output(ctrl, x_des + np.array([0.05, 0.03, 0.0]), dq, 4.0)
        after[step] = float(ctrl.theta_hat[0])
    ex, si = outs['explicit'], outs['semi_implicit']
    assert ex.region is Region.IR_DR
    y_col = ex.adaptive_term_nm / MASS_KG
    update = 1e-3 * 0.2 * float(y_col @ ex.sliding_joint)
    assert abs(update) > 1e-6
    assert after['explicit'] == pytest.approx(MASS_KG - update, rel=1e-12)
    assert ex.theta_hat[0] == pytest.approx(MASS_KG, rel=1e-15)       # the estimate term c used
    assert after['semi_implicit'] == pytest.approx(MASS_KG - update, rel=1e-12)
    assert si.theta_hat[0] == pytest.approx(MASS_KG - update, rel=1e-12)
    np.testing.assert_allclose(si.adaptive_term_nm, y_col * (MASS_KG - update), rtol=1e-12)
    # one sample of parameter storage + model-term work, theta_true = 0: closed forms
    theta, gain, dt, ys = 0.0, 0.2, 1e-3, float(y_col @ ex.sliding_joint)
    for out, sign in ((ex, 1.0), (si, -1.0)):
        th_used = float(out.theta_hat[0])
        storage_change = 0.5 * ((theta - (MASS_KG - update)) ** 2
                                - (theta - MASS_KG) ** 2) / gain
        work = -dt * ys * (theta - th_used)
        assert storage_change + work == pytest.approx(sign * 0.5 * dt ** 2 * gain * ys ** 2,
                                                      rel=1e-9)
