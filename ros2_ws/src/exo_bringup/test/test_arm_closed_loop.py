# SPDX-License-Identifier: Apache-2.0
"""Closed loop of the simulated arm and the region controller: passivity (eq. 3.27/3.32),
the interaction term never adding energy (eq. 3.24), Theorem 2 (convergence to H-DR, stopping
in SS-SR), and the start of the ch. 3.5.1 simulation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from exo_bringup.arm import scenarios
from exo_bringup.arm.loop import ArmLog, run_closed_loop
from exo_low_level.arm.controller import (
    ArmControllerParams,
    EngineerSettings,
    RegionController,
    TherapistSettings,
)
from exo_low_level.arm.models import NominalPlanarArm
from exo_low_level.arm.regions import Region
from exo_low_level.arm.trajectory import QuinticLine
from exo_plant_sim.arm.human import ConstantForce, RandomForce
from exo_plant_sim.arm.models import PlanarArm
from exo_plant_sim.arm.plant import ArmPlant, ArmPlantParams

DT = 1e-3


def _setup(rng, offset_m, interaction=True, trajectory=None, dq0=None, adapt=True,
           theta_scale=0.5):
    """Planar arm without friction or delay (the passivity proof's plant), the controller with its
    own nominal model, gains with dt alpha max k_p << 1 so the sampled loop is close to the
    continuous one."""
    model = PlanarArm()
    traj = trajectory or QuinticLine(duration_s=10.0)
    x0 = traj.evaluate(0.0)[0] + np.asarray(offset_m)
    plant = ArmPlant(model, ArmPlantParams(internal_rate_hz=1.0 / DT),
                     model.inverse_kinematics(x0),
                     rng.normal(0.0, 0.3, 2) if dq0 is None else dq0)
    params = ArmControllerParams(
        TherapistSettings(a_h_m=0.02, k1_n_per_m=2000.0, a_per_m2=1000.0, p_n_per_m=0.1,
                          beta_rad=math.pi / 6, sigma_rad=math.pi / 2),
        EngineerSettings(ks_nm_s_per_rad=(2.0,), alpha=0.05,
                         adaptation_gain=(0.05,) if adapt else (),
                         theta_hat0=tuple(theta_scale * model.parameters()), x_i_m=(0.0, 0.0),
                         torque_limit_nm=(1e3,), interaction_enabled=interaction))
    return plant, RegionController(NominalPlanarArm(), traj, params)


def _random_offset(rng) -> np.ndarray:
    """Start anywhere from H-DR to SS-SR (a_h = 0.02, a_r = 0.1015, a_t = 0.1115 m)."""
    angle = rng.uniform(0.0, 2.0 * math.pi)
    return rng.uniform(0.0, 0.125) * np.array([math.cos(angle), math.sin(angle)])


def _integral(values: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(0.5 * DT * (values[1:] + values[:-1]))])


def _energy(log: ArmLog):
    d_v = log.storage_j - log.storage_j[0]
    return d_v, _integral(log.dissipation_w), _integral(log.interaction_power_w)


@settings(max_examples=4, deadline=None, phases=(Phase.explicit, Phase.reuse, Phase.generate))
@given(seed=st.integers(0, 2 ** 31 - 1))
def test_passivity_without_interaction_controller(seed):
    """Eq. 3.32: int s^T J^T f_h = V(t) - V(0) + int W, so V(t) - V(0) <= input energy."""
    rng = np.random.default_rng(seed)
    plant, ctrl = _setup(rng, _random_offset(rng), interaction=False)
    log = run_closed_loop(plant, ctrl, RandomForce(rng, 2, scale_n=3.0), 1.0, DT)
    d_v, e_w, e_in = _energy(log)
    scale = log.storage_j[0] + e_w[-1]
    assert np.all(d_v <= e_in + 0.01 * scale)                       # passivity
    assert np.max(np.abs(d_v + e_w - e_in)) <= 0.01 * scale         # the energy balance itself
    assert e_w[-1] > 0.0 and np.all(log.storage_j >= 0.0)


# Starts in TS-SR between x_i and x_des that the hypothesis test above found: with the printed
# stiffness in S-SR (k_p of the short delta x of eq. 3.4) the 1 kHz loop injected energy
# (balance errors 5.7 %, 110 %, 33 %, 2.8 % of V(0) + int W) and reached 54, 1000, 651, 78 N m
# (doc/arm_controller.md, 'Energy injection in TS-SR').
TS_SR_SEEDS = (268435456, 1566923138, 1033071480, 1243185673)


def _passivity_run(seed, form=None):
    rng = np.random.default_rng(seed)
    plant, ctrl = _setup(rng, _random_offset(rng), interaction=False)
    if form is not None:
        eng = dataclasses.replace(ctrl.params.engineer, stop_stiffness_form=form)
        ctrl.set_params(dataclasses.replace(ctrl.params, engineer=eng))
    log = run_closed_loop(plant, ctrl, RandomForce(rng, 2, scale_n=3.0), 1.0, DT)
    d_v, e_w, e_in = _energy(log)
    return log, d_v, e_w, e_in, log.storage_j[0] + e_w[-1]


@pytest.mark.parametrize('seed', TS_SR_SEEDS)
def test_transition_region_starts_keep_the_energy_balance_and_a_bounded_torque(seed):
    """Eq. 3.32 on the seeds above, and the torque stays far from the 1000 N m limit."""
    log, d_v, e_w, e_in, scale = _passivity_run(seed)
    assert Region(int(log.region[0])) in (Region.TS_SR, Region.SS_SR)
    assert np.all(d_v <= e_in + 0.01 * scale)
    assert np.max(np.abs(d_v + e_w - e_in)) <= 0.01 * scale
    assert e_w[-1] > 0.0 and np.all(log.storage_j >= 0.0)
    assert np.max(np.abs(log.torque_nm)) < 25.0 and not np.any(log.saturated)


def test_printed_stop_stiffness_reproduces_the_defect():
    """The regression above can fail: the printed form on seed 1566923138 hits the limit."""
    log, d_v, e_w, e_in, scale = _passivity_run(1566923138, form='printed')
    assert np.any(log.saturated)
    assert np.max(np.abs(d_v + e_w - e_in)) > 0.5 * scale


@pytest.mark.parametrize('seed', [1107076501, 461373844])
def test_semi_implicit_adaptation_step_keeps_the_balance_of_fast_r_dr_sweeps(seed):
    """The remaining failures of the passivity test (doc/arm_controller.md, 'Remaining
    failures'): the forward-Euler update of eq. 3.9 misses the 1 % balance on these seeds (1.5 %);
    applying the same update before term c keeps it."""
    results = {}
    for step in ('explicit', 'semi_implicit'):
        rng = np.random.default_rng(seed)
        plant, ctrl = _setup(rng, _random_offset(rng), interaction=False)
        eng = dataclasses.replace(ctrl.params.engineer, adaptation_step=step)
        ctrl.set_params(dataclasses.replace(ctrl.params, engineer=eng))
        log = run_closed_loop(plant, ctrl, RandomForce(rng, 2, scale_n=3.0), 1.0, DT)
        d_v, e_w, e_in = _energy(log)
        scale = log.storage_j[0] + e_w[-1]
        results[step] = np.max(np.abs(d_v + e_w - e_in)) / scale
        assert np.all(d_v <= e_in + 0.01 * scale)
    assert results['explicit'] > 0.01
    assert results['semi_implicit'] <= 0.01


@settings(max_examples=4, deadline=None, phases=(Phase.explicit, Phase.reuse, Phase.generate))
@given(seed=st.integers(0, 2 ** 31 - 1))
def test_interaction_controller_never_adds_energy(seed):
    """Eqs. 3.24 and 3.36: s^T J^T (C_x + f_h) <= 0 at every sample, hence V(t) <= V(0)."""
    rng = np.random.default_rng(seed)
    plant, ctrl = _setup(rng, _random_offset(rng), interaction=True)
    log = run_closed_loop(plant, ctrl, RandomForce(rng, 2, scale_n=3.0), 1.0, DT)
    assert np.all(log.interaction_power_w <= 1e-12)
    d_v, e_w, e_in = _energy(log)
    scale = log.storage_j[0] + e_w[-1]
    assert np.all(d_v <= 0.01 * scale)
    assert np.max(np.abs(d_v + e_w - e_in)) <= 0.01 * scale


@pytest.mark.parametrize('adapt', [False, True])
def test_converges_to_the_human_dominant_region(adapt):
    """Theorem 2: from R-DR (DR-DR) the region error e_r goes to zero and dx -> dx_des.

    With the exact model the end effector enters H-DR; with a 50 % wrong initial estimate and
    the update law (3.9) running, e_r shrinks to a small fraction of its start (the
    convergence is asymptotic: k_p vanishes quadratically at a_h)."""
    rng = np.random.default_rng(1)
    plant, ctrl = _setup(rng, (0.0, 0.07), dq0=np.zeros(2), adapt=adapt,
                         theta_scale=0.5 if adapt else 1.0)
    log = run_closed_loop(plant, ctrl, ConstantForce((0.0, 0.0)), 2.0, DT)
    assert Region(int(log.region[0])) is Region.DR_DR
    tail = log.time_s > 1.5
    if adapt:
        assert np.max(log.region_error_m[tail]) < 0.02 * log.region_error_m[0]
    else:
        assert np.all(log.region[tail] == Region.H_DR)
        assert np.max(log.velocity_error_m_s[tail]) < 1e-3
    assert np.max(log.velocity_error_m_s[tail]) < 5e-3
    assert np.all(np.diff(log.storage_j) <= 1e-6 * log.storage_j[0])  # V non-increasing


def test_stops_in_the_safety_stop_region_and_resumes_when_the_path_returns():
    """Theorem 2, S-SR: damped to rest (the human force cancelled) and kept there; the path
    passes the stopped arm later and the controller takes over again."""
    rng = np.random.default_rng(2)
    traj = QuinticLine(start_m=(0.4, 0.3), end_m=(0.1, 0.3), duration_s=3.0)
    plant, ctrl = _setup(rng, (-0.25, 0.0), trajectory=traj, dq0=np.array([0.4, -0.3]),
                         adapt=False)
    push = RandomForce(rng, 2, scale_n=2.0)
    log = run_closed_loop(plant, ctrl, push, 4.5, DT)
    assert Region(int(log.region[0])) is Region.SS_SR
    speed = np.linalg.norm(log.dx_m_s, axis=1)
    engaged = np.flatnonzero(log.region != Region.SS_SR)
    assert engaged.size, 'the path never came back'
    stopped = (log.time_s > 0.8) & (log.time_s < log.time_s[engaged[0]])
    assert stopped.sum() > 300
    assert np.max(speed[stopped]) < 2e-3
    x_stop = log.x_m[stopped]
    assert np.max(np.linalg.norm(x_stop - x_stop[0], axis=1)) < 2e-3
    # resumed: robot-dominant control pulls the arm in once the path is back within a_r
    assert log.time_s[engaged[0]] > 0.8
    assert Region(int(log.region[-1])) in (Region.H_DR, Region.IR_DR, Region.DR_DR)
    assert log.distance_m[-1] < log.distance_m[np.searchsorted(log.time_s, 3.5)]


def test_sim3d_starts_in_safety_stop_and_holds_still():
    """Ch. 3.5.1: ||Delta x_0|| = 0.3366 m > a_r: the arm does not move at first."""
    scn = scenarios.build('sim3d')
    log = run_closed_loop(scn.plant, scn.controller, scn.human, 0.75, scn.dt_s)
    assert log.distance_m[0] == pytest.approx(0.3366, abs=1e-4)
    assert np.all(log.region == Region.SS_SR)
    assert np.max(np.linalg.norm(log.x_m - log.x_m[0], axis=1)) < 1e-4
    np.testing.assert_allclose(log.x_m[0], [0.5430, 0.3698, 0.6078], atol=6e-5)
