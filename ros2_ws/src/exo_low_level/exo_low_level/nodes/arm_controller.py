# SPDX-License-Identifier: Apache-2.0
"""arm_controller: the region-based passivity controller of the rehabilitation arm (ch. 3.3).

Topics:
    subscribes ``/arm/state`` (exo_msgs/ArmState) and ``/arm/human_force`` (exo_msgs/HumanForce);
    publishes ``/arm/command`` (exo_msgs/ArmCommand: joint torques, the adaptive term
    ``Y_d theta_hat`` and the feedback terms), ``/arm/controller_state`` (exo_msgs/ArmState with
    the region of the sample: REGION_* and ``region_value = ||Delta x||``) and
    ``/arm/controller/faults`` (exo_msgs/FaultStatus).
Services:
    ``/arm/controller/reset`` (std_srvs/Trigger): start a new repetition (trajectory time 0,
    theta_hat back to theta_hat0).

The command for tick k is computed once the state and the force of tick k have arrived. A state
whose force does not arrive within ``force_timeout_ticks`` ticks is controlled with zero human
force (FAULT_SENSOR); a state with NaN/inf is answered with zero torque (FAULT_NONFINITE_INPUT).

Parameters: therapist-facing ``therapist.*`` (a_h_m, k1_n_per_m, a_per_m2, p_n_per_m, beta_rad,
sigma_rad, pause_in_stop) and engineer-facing ``engineer.*`` (ks_nm_s_per_rad, alpha,
adaptation_gain, theta_hat0, h_t_m, w_s_m_s, x_i_m, torque_limit_nm, max_modifier_inverse_gain)
may be changed at run time (between repetitions); a change is validated by building the settings
and refused with the reason (e.g. ``a_h_m`` not below ``a_r``). ``arm``, ``trajectory`` and
``rate_hz`` are read-only.
"""

from __future__ import annotations

import math

import numpy as np
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from exo_low_level.arm.controller import (
    ArmControllerParams,
    EngineerSettings,
    RegionController,
    TherapistSettings,
)
from exo_low_level.arm.models import NOMINAL_MODELS
from exo_low_level.arm.trajectory import CircleTrajectory, QuinticLine
from exo_msgs.msg import ArmCommand, ArmState, FaultStatus, HumanForce
from exo_safety.runtime import CONTROL_QOS, STREAM_QOS, FaultLatch, run_node

CONTROLLER_ID = 'region_passivity'

_THERAPIST_FIELDS = ('a_h_m', 'k1_n_per_m', 'a_per_m2', 'p_n_per_m', 'beta_rad', 'sigma_rad',
                     'pause_in_stop')
_ENGINEER_FIELDS = ('ks_nm_s_per_rad', 'alpha', 'adaptation_gain', 'theta_hat0', 'h_t_m',
                    'w_s_m_s', 'x_i_m', 'torque_limit_nm', 'max_modifier_inverse_gain',
                    'stop_stiffness_form', 'adaptation_step')
_TUPLE_FIELDS = ('ks_nm_s_per_rad', 'adaptation_gain', 'theta_hat0', 'x_i_m', 'torque_limit_nm')

# arm defaults: the ch. 3.5.2 testbed (2-D, in SI from the cm reading) and ch. 3.5.1 (3-D)
_DEFAULTS = {
    'planar': (TherapistSettings(a_h_m=0.05, k1_n_per_m=50.0, a_per_m2=3000.0, p_n_per_m=0.1,
                                 beta_rad=math.pi / 6.0, sigma_rad=math.pi / 2.0),
               EngineerSettings(ks_nm_s_per_rad=(0.5,), alpha=0.01, adaptation_gain=(1e-3,),
                                theta_hat0=(0.0, 0.0, 0.0), x_i_m=(0.0, 0.0),
                                torque_limit_nm=(20.0,))),
    # theta_hat0: the true base parameters of the ch. 3.5.1 links (L = 0: the controller's model)
    'rrr': (TherapistSettings(),
            EngineerSettings(theta_hat0=(3.0, 0.625, 0.25, 0.125, 2.0, 1.0, 14.715, 4.905))),
}
_TEXT = {
    'a_h_m': 'human-dominant radius a_h, m (therapist)',
    'k1_n_per_m': 'stiffness scale k_1, N/m (therapist; sets a_r with a, p)',
    'a_per_m2': 'stiffness width a, 1/m^2 (therapist; sets a_i, a_r)',
    'p_n_per_m': 'quantization step p defining a_r (k_p(a_r) = p), N/m',
    'beta_rad': 'retaining half-angle beta in [0, pi/2] (therapist)',
    'sigma_rad': 'projecting width sigma in [0, pi/2] (therapist)',
    'pause_in_stop': 'freeze the desired trajectory while in SS-SR (therapist)',
    'ks_nm_s_per_rad': 'diagonal of K_s, N m s/rad (engineer)',
    'alpha': 'alpha of eq. 3.8, m/(N s) (engineer)',
    'adaptation_gain': 'diagonal of L (eq. 3.9), empty = no adaptation (engineer)',
    'theta_hat0': 'initial parameter estimate (engineer)',
    'h_t_m': 'TS-SR width h_t, m (engineer)',
    'w_s_m_s': 'mu_s saturation width w_s, m/s (engineer)',
    'x_i_m': 'time-invariant reference x_i, m (engineer)',
    'torque_limit_nm': 'joint torque limits, N m (engineer)',
    'max_modifier_inverse_gain': 'bound on ||Mod^-1|| in TS-SR (engineer)',
    'stop_stiffness_form': "'capped' (k_p at most p in S-SR, default) or 'printed' (engineer)",
    'adaptation_step': "update law (3.9) step: 'semi_implicit' (default) or 'explicit' (engineer)",
}


def _declared_value(value: object) -> object:
    if isinstance(value, tuple):
        return [float(v) for v in value] if value else [0.0]
    return value


class ArmControllerNode(FaultLatch, Node):
    """See the module docstring."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('arm_controller', **kwargs)
        self.declare_parameter('arm', 'planar', ParameterDescriptor(
            description="'planar' (ch. 3.5.2 testbed) or 'rrr' (ch. 3.5.1)", read_only=True))
        self.declare_parameter('trajectory', 'default', ParameterDescriptor(
            description="'line' (ch. 3.5.2), 'circle' (ch. 3.5.1) or 'default' (by arm)",
            read_only=True))
        self.declare_parameter('rate_hz', 500.0, ParameterDescriptor(
            description='control rate; dt = 1 / rate_hz', read_only=True,
            floating_point_range=[FloatingPointRange(from_value=1.0, to_value=20000.0)]))
        self.declare_parameter('force_timeout_ticks', 3, ParameterDescriptor(
            description='ticks to wait for the force of a state before using zero force',
            integer_range=[IntegerRange(from_value=0, to_value=10000, step=1)]))
        arm = self.get_parameter('arm').value
        if arm not in NOMINAL_MODELS:
            raise ValueError(f'arm must be one of {tuple(NOMINAL_MODELS)}, got {arm!r}')
        therapist, engineer = _DEFAULTS[arm]
        for name in _THERAPIST_FIELDS:
            self.declare_parameter(f'therapist.{name}', getattr(therapist, name),
                                   ParameterDescriptor(description=_TEXT[name]))
        for name in _ENGINEER_FIELDS:
            self.declare_parameter(f'engineer.{name}', _declared_value(getattr(engineer, name)),
                                   ParameterDescriptor(description=_TEXT[name]))
        kind = self.get_parameter('trajectory').value
        if kind == 'default':
            kind = 'line' if arm == 'planar' else 'circle'
        if kind not in ('line', 'circle'):
            raise ValueError(f"trajectory must be 'line', 'circle' or 'default', got {kind!r}")
        trajectory = QuinticLine() if kind == 'line' else CircleTrajectory()
        self.dt_s = 1.0 / self.get_parameter('rate_hz').value
        self.core = RegionController(NOMINAL_MODELS[arm](), trajectory, self._params({}))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._cmd_pub = self.create_publisher(ArmCommand, 'arm/command', STREAM_QOS)
        self._state_pub = self.create_publisher(ArmState, 'arm/controller_state', STREAM_QOS)
        self._fault_pub = self.create_publisher(FaultStatus, 'arm/controller/faults', 10)
        self.create_subscription(ArmState, 'arm/state', self._on_state, CONTROL_QOS)
        self.create_subscription(HumanForce, 'arm/human_force', self._on_force, CONTROL_QOS)
        self.create_service(Trigger, 'arm/controller/reset', self._on_reset)

        self._states: dict[int, ArmState] = {}
        self._forces: dict[int, HumanForce] = {}
        self._last_commanded_tick = -1
        self.last_output = None
        self.commands = 0
        self.nonfinite_count = 0
        self.missing_force_count = 0
        self.saturated_count = 0
        self.latched_flags = 0
        self.create_timer(1.0, self._publish_faults)

    # -- parameters ----------------------------------------------------------------------------
    def _params(self, changes: dict[str, object]) -> ArmControllerParams:
        def value(key: str) -> object:
            return changes.get(key, self.get_parameter(key).value)

        t = {name: value(f'therapist.{name}') for name in _THERAPIST_FIELDS}
        e = {name: value(f'engineer.{name}') for name in _ENGINEER_FIELDS}
        for name in _TUPLE_FIELDS:
            seq = tuple(float(v) for v in e[name])   # type: ignore[union-attr]
            if name in ('adaptation_gain', 'theta_hat0') and seq == (0.0,):
                seq = ()
            e[name] = seq
        for name, val in list(t.items()) + list(e.items()):
            if isinstance(val, int) and not isinstance(val, bool):
                (t if name in t else e)[name] = float(val)
        return ArmControllerParams(TherapistSettings(**t), EngineerSettings(**e))  # type: ignore

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in params}
        if not any(k.startswith(('therapist.', 'engineer.')) for k in changes):
            return SetParametersResult(successful=True)
        try:
            new = self._params(changes)
            probe = RegionController(self.core.model, self.core.trajectory, new)
        except (TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        del probe
        self.core.set_params(new)
        self.get_logger().info(f'settings changed: a_h={new.therapist.a_h_m} m, '
                               f'a_i={self.core.a_i_m:.4g} m, a_r={self.core.a_r_m:.4g} m')
        return SetParametersResult(successful=True)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.core.reset()
        response.success = True
        response.message = 'new repetition: trajectory time 0, theta_hat = theta_hat0'
        return response

    # -- data flow -----------------------------------------------------------------------------
    def _on_state(self, msg: ArmState) -> None:
        self._states[msg.tick] = msg
        if msg.tick in self._forces:
            self._compute(msg.tick)
        self._flush_missing_forces(msg.tick)
        self._prune(msg.tick)

    def _on_force(self, msg: HumanForce) -> None:
        self._forces[msg.tick] = msg
        if msg.tick in self._states:
            self._compute(msg.tick)

    def _flush_missing_forces(self, latest_tick: int) -> None:
        limit = self.get_parameter('force_timeout_ticks').value
        for tick in sorted(t for t in self._states if latest_tick - t >= limit):
            if tick > self._last_commanded_tick and tick not in self._forces:
                self.missing_force_count += 1
                self._raise(FaultStatus.FAULT_SENSOR,
                            f'no force for tick {tick}: controlled with zero human force')
                self._compute(tick, force_missing=True)

    def _prune(self, tick: int) -> None:
        for store in (self._states, self._forces):
            for k in [k for k in store if k < tick - 50]:
                del store[k]

    def _compute(self, tick: int, force_missing: bool = False) -> None:
        if tick <= self._last_commanded_tick:
            return
        state = self._states.pop(tick)
        m, n = self.core.model.n_task, self.core.model.n_joints
        force = (np.zeros(m) if force_missing
                 else np.asarray(self._forces.pop(tick).force_n, float))
        self._last_commanded_tick = tick
        q = np.asarray(state.joint_position_rad, float)
        dq = np.asarray(state.joint_velocity_rad_s, float)
        cmd = ArmCommand()
        cmd.header = state.header
        cmd.tick = tick
        cmd.controller = CONTROLLER_ID
        try:
            out = self.core.step(self.dt_s, q, dq, force)
        except ValueError as exc:
            self.nonfinite_count += 1
            self._raise(FaultStatus.FAULT_NONFINITE_INPUT, f'tick {tick}: {exc}: zero torque')
            cmd.joint_torque_nm = [0.0] * n
            cmd.fault_flags = FaultStatus.FAULT_NONFINITE_INPUT
            self._cmd_pub.publish(cmd)
            return
        self.last_output = out
        cmd.joint_torque_nm = [float(v) for v in out.joint_torque_nm]
        cmd.adaptive_term_nm = [float(v) for v in out.adaptive_term_nm]
        cmd.feedback_term_nm = [float(v) for v in (out.stiffness_term_nm + out.sliding_term_nm
                                                   + out.interaction_torque_nm)]
        if out.saturated:
            self.saturated_count += 1
            cmd.fault_flags |= FaultStatus.FAULT_TORQUE_LIMIT
        if force_missing:
            cmd.fault_flags |= FaultStatus.FAULT_SENSOR
        self._cmd_pub.publish(cmd)
        self.commands += 1
        report = ArmState()
        report.header = state.header
        report.tick = tick
        report.joint_position_rad = list(state.joint_position_rad)
        report.joint_velocity_rad_s = list(state.joint_velocity_rad_s)
        report.task_position_m = [float(v) for v in out.x_m]
        report.task_velocity_m_s = [float(v) for v in out.dx_m_s]
        report.region = out.region.coarse
        report.region_value = out.distance_m
        report.fault_flags = cmd.fault_flags
        self._state_pub.publish(report)

    # -- faults --------------------------------------------------------------------------------
    def _publish_faults(self, active: int = 0, text: str = '') -> None:
        msg = FaultStatus()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.node_name = self.get_name()
        msg.fault_flags = active
        msg.latched_flags = self.latched_flags
        msg.nonfinite_rejected_count = self.nonfinite_count
        msg.stale_count = self.missing_force_count
        msg.out_of_range_count = self.saturated_count
        msg.message = text
        self._fault_pub.publish(msg)


def main(args: list[str] | None = None) -> None:
    run_node(ArmControllerNode, args)


if __name__ == '__main__':
    main()

