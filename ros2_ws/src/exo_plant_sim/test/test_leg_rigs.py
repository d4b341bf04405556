# SPDX-License-Identifier: Apache-2.0
"""The knee-ankle stance rig and the hip swing rig (exo_plant_sim.leg.rigs)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo_plant_sim.leg.rigs import (
    HipRigParams,
    HipSwingRig,
    KneeAnkleRigParams,
    KneeAnkleStanceRig,
)
from exo_plant_sim.leg.swing import LinearSwingLeg, NonlinearSwingLeg, SwingLegParams

DT = 0.002


def test_inverse_dynamics_is_the_inverse_of_the_forward_model() -> None:
    rig = KneeAnkleStanceRig(KneeAnkleRigParams(), np.random.default_rng(0))
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, dq, ddq = rng.normal(0, 0.3, 2), rng.normal(0, 1.0, 2), rng.normal(0, 3.0, 2)
        tau = rig.inverse_dynamics(q, dq, ddq)
        np.testing.assert_allclose(rig.leg.accelerations(q, dq, tau), ddq, rtol=1e-9, atol=1e-9)


def test_reference_derivatives_match_finite_differences() -> None:
    rig = KneeAnkleStanceRig(KneeAnkleRigParams(), np.random.default_rng(0))
    t_st = rig.params.stance_fraction * rig.period_s
    h = 1e-6
    for phase in (0.1, 0.5, 0.8):
        q, dq, ddq = rig.reference(phase)
        qp, dqp, _ = rig.reference(phase + h / t_st)
        qm, dqm, _ = rig.reference(phase - h / t_st)
        np.testing.assert_allclose(dq, (qp - qm) / (2 * h), rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(ddq, (dqp - dqm) / (2 * h), rtol=1e-5, atol=1e-6)
    assert np.all(np.abs(rig.leg.dq - rig.reference(0.0)[1]) < 1e-12)  # arrives moving


def test_unassisted_leg_follows_the_human_reference_through_stance_and_swing() -> None:
    rig = KneeAnkleStanceRig(KneeAnkleRigParams(), np.random.default_rng(4))
    s = rig.start()
    assert s.heel_contact
    worst, strides, contact_ticks = 0.0, set(), 0
    for _ in range(int(3.3 / DT)):
        start, period, scale = rig.stride_start_s, rig.period_s, rig.scale
        if s.heel_contact:
            phase = (s.time_s - start) / (rig.params.stance_fraction * period)
            ref = rig.reference(phase)[0]
            worst = max(worst, abs(-s.ankle_angle_rad - ref[0]), abs(s.knee_angle_rad - ref[1]))
            contact_ticks += 1
        strides.add(round(start, 6))
        assert scale > 0.0
        s = rig.update(DT, 0.0, 0.0)
    assert len(strides) >= 3  # new strides with their own period
    assert worst < 0.01  # rad: feed-forward plus impedance tracks the reference
    assert 0.5 < contact_ticks * DT / 3.3 < 0.75  # stance about 62 % of the time


def test_exo_torque_moves_the_leg_and_is_reported_in_exo_msgs_convention() -> None:
    a = KneeAnkleStanceRig(KneeAnkleRigParams(stride_period_sd_s=0.0, amplitude_sd=0.0),
                           np.random.default_rng(0))
    b = KneeAnkleStanceRig(KneeAnkleRigParams(stride_period_sd_s=0.0, amplitude_sd=0.0),
                           np.random.default_rng(0))
    for _ in range(100):
        sa = a.update(DT, 20.0, 0.0)  # 20 N m plantarflexion
        sb = b.update(DT, 0.0, 0.0)
    assert sa.ankle_torque_nm == pytest.approx(20.0)
    assert sa.ankle_angle_rad > sb.ankle_angle_rad + 1e-3  # plantarflexed relative to unassisted


@pytest.mark.parametrize('bad', [math.nan, math.inf])
def test_bad_commands_are_rejected_or_saturated_and_counted(bad: float) -> None:
    rig = KneeAnkleStanceRig(KneeAnkleRigParams(), np.random.default_rng(0))
    s = rig.update(DT, bad, 1.0)
    assert s.fault_flags == KneeAnkleStanceRig.FAULT_NONFINITE_INPUT
    assert (s.ankle_torque_nm, s.knee_torque_nm) == (0.0, 0.0)
    s = rig.update(DT, 500.0, 0.0)
    assert s.fault_flags == KneeAnkleStanceRig.FAULT_OUT_OF_RANGE_COMMAND
    assert s.ankle_torque_nm == pytest.approx(60.0)
    assert rig.rejected == 2
    hip = HipSwingRig(HipRigParams(), np.random.default_rng(0))
    s = hip.update(DT, bad)
    assert s.fault_flags == HipSwingRig.FAULT_NONFINITE_INPUT and s.hip_torque_nm == 0.0
    s = hip.update(DT, -100.0)
    assert s.fault_flags == HipSwingRig.FAULT_OUT_OF_RANGE_COMMAND
    assert s.hip_torque_nm == pytest.approx(-30.0)
    assert np.all(np.isfinite(hip.leg.state))


@pytest.mark.parametrize('model,cls', [('linear', LinearSwingLeg),
                                       ('nonlinear', NonlinearSwingLeg)])
def test_hip_rig_is_the_swing_leg_under_human_plus_exo_torque(model: str, cls: type) -> None:
    p = HipRigParams(model=model, human_amplitude_nm=2.0, human_frequency_hz=1.0,
                     human_bias_nm=0.3)
    rig = HipSwingRig(p, np.random.default_rng(0))
    leg = cls(SwingLegParams())
    for k in range(300):
        exo = 0.5 * math.cos(0.01 * k)
        tau_h = 0.3 + 2.0 * math.sin(2 * math.pi * k * DT)
        assert rig.human_torque_nm(k * DT) == pytest.approx(tau_h, abs=1e-12)
        s = rig.update(DT, exo)
        leg.step(DT, tau_h + exo)
    assert s.hip_angle_rad == pytest.approx(leg.hip_angle_rad, abs=1e-12)
    assert s.hip_velocity_rad_s == pytest.approx(leg.hip_velocity_rad_s, abs=1e-12)


@pytest.mark.parametrize('cls,field,value', [
    (KneeAnkleRigParams, 'stance_fraction', 1.2),
    (KneeAnkleRigParams, 'ankle_stiffness_nm_per_rad', -1.0),
    (KneeAnkleRigParams, 'stride_period_s', math.nan),
    (HipRigParams, 'model', 'rigid'),
    (HipRigParams, 'max_exo_torque_nm', 0.0),
])
def test_bad_parameters_are_refused_by_name(cls: type, field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field if field != 'model' else 'model'):
        cls(**{field: value})
