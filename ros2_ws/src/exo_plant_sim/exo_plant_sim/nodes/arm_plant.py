# SPDX-License-Identifier: Apache-2.0
"""arm_plant: the simulated rehabilitation arm (thesis ch. 3.5) as a ROS 2 node.

Topics:
    publishes ``/arm/state`` (exo_msgs/ArmState, measured joint and task state) and
    ``/arm/human_force`` (exo_msgs/HumanForce, the force sensor) once per tick,
    ``/arm/plant/faults`` (exo_msgs/FaultStatus), and ``/clock`` in lockstep mode;
    subscribes ``/arm/command`` (exo_msgs/ArmCommand, joint torques).

Modes (as ankle_plant): ``lockstep`` publishes tick k and steps only when the command for tick k
arrives (zero torque after ``lockstep_timeout_s`` of wall time, FAULT_LOCKSTEP_TIMEOUT; tick 0 goes
out once ``min_state_subscribers`` are matched, or on :meth:`ArmPlantNode.kick`); ``realtime``
steps on a timer with the latest command (zero torque once it is older than
``command_timeout_ticks``, FAULT_STALE_COMMAND). A command with NaN/inf or the wrong size is
rejected and replaced by zero torque (FAULT_NONFINITE_INPUT / FAULT_OUT_OF_RANGE_COMMAND).

Drive boundary (:mod:`exo_safety.drive`, prefix ``/arm``): the arm comes up disarmed and applies
torque only after ``/arm/drive/arm``; a command beyond ``safety.max_joint_torque_nm``, non-finite
or whose tick answers no recent state is refused (zero torque); no accepted command for
``safety.command_timeout_s`` (real time), an e-stop (``/arm/drive/estop``, ``/arm/estop``) or a
joint state outside its physical range latches a protective stop (reset + arm to move again).

The simulated human (``human``: none, constant, random) acts on the true state; the published
force is the sensor reading (after the sensing delay). All physical settings are read-only.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

from exo_msgs.msg import ArmCommand, ArmState, FaultStatus, HumanForce
from exo_plant_sim.arm.human import ConstantForce, HumanForceModel, RandomForce
from exo_plant_sim.arm.models import LinearInParametersArm, PlanarArm, RRRArm
from exo_plant_sim.arm.plant import ArmPlant, ArmPlantParams, ArmSample
from exo_safety.guard import GuardLimits
from exo_safety.limits import SafetyFileError, joint_guard_limits
from exo_safety.plant_node import PlantNode
from exo_safety.runtime import CONTROL_QOS, EVENT_QOS, STREAM_QOS, run_node

# planar: x = [0.4 0.31] m, 1 cm off the ch. 3.5.2 path start; rrr: the ch. 3.5.1 q0
_DEFAULT_Q0 = {'planar': [-0.10342728, 1.52547469], 'rrr': [2.3, 2.7, 1.2]}

# (name, default, min, max, description): ArmPlantParams fields, read-only
_PLANT_PARAMS = (
    ('viscous_friction_nm_s_per_rad', 0.0, 0.0, 100.0, 'joint viscous friction'),
    ('coulomb_friction_nm', 0.0, 0.0, 100.0, 'joint Coulomb friction (tanh-smoothed)'),
    ('coulomb_smoothing_rad_s', 0.01, 1e-6, 10.0, 'velocity scale of the Coulomb smoothing'),
    ('torque_limit_nm', 500.0, 1e-3, 1e4, 'actuator saturation per joint'),
    ('actuation_delay_s', 0.0, 0.0, 1.0, 'torque command delay (testbed: 0.05 s, ch. 3.5.2)'),
    ('sensing_delay_s', 0.0, 0.0, 1.0, 'joint state and force sensor delay'),
    ('internal_rate_hz', 4000.0, 10.0, 100000.0, 'RK4 integration rate'),
    ('force_noise_n', 0.0, 0.0, 100.0, 'force sensor white noise'),
)


def _float_param(lo: float, hi: float, text: str, read_only: bool = True) -> ParameterDescriptor:
    return ParameterDescriptor(description=text, read_only=read_only, floating_point_range=[
        FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)])


def make_model(arm: str) -> LinearInParametersArm:
    """'planar' (ch. 3.5.2-like testbed) or 'rrr' (ch. 3.5.1 simulation)."""
    if arm == 'planar':
        return PlanarArm()
    if arm == 'rrr':
        return RRRArm()
    raise ValueError(f"arm must be 'planar' or 'rrr', got {arm!r}")


class ArmPlantNode(PlantNode):
    """See the module docstring."""

    device_kind = 'arm'
    safety_prefix = 'arm'
    min_subscribers_param = 'min_state_subscribers'

    def __init__(self, **kwargs: object) -> None:
        super().__init__('arm_plant', **kwargs)
        ro = ParameterDescriptor
        self._declare_stepping_parameters(rate_range=(1.0, 20000.0), rate_text='control rate',
                                          min_subscribers=1)
        self.declare_parameter('arm', 'planar', ro(description="'planar' or 'rrr'",
                                                   read_only=True))
        self.declare_parameter('initial_joint_position_rad', [0.0], ro(
            description='q0; [0.0] = the arm default (planar near the ch. 3.5.2 path start, '
                        'rrr the ch. 3.5.1 q0)', read_only=True))
        for name, default, lo, hi, text in _PLANT_PARAMS:
            self.declare_parameter(name, default, _float_param(lo, hi, text))
        self.declare_parameter('human', 'none', ro(description="simulated human: 'none', "
                                                   "'constant' or 'random'", read_only=True))
        self.declare_parameter('human_force_n', [0.0], ro(
            description="constant human force (task space), or the RMS scale of 'random' "
                        '(first entry)', read_only=True))
        self.declare_parameter('seed', 0, ro(
            description='seed of the plant/human generator', read_only=True,
            integer_range=[IntegerRange(from_value=0, to_value=2**31 - 1, step=1)]))

        gp = self.get_parameter
        arm = gp('arm').value
        model = make_model(arm)
        q0 = list(gp('initial_joint_position_rad').value)
        if q0 == [0.0]:
            q0 = _DEFAULT_Q0[arm]
        rng = np.random.default_rng(int(gp('seed').value))
        params = ArmPlantParams(**{name: gp(name).value for name, *_ in _PLANT_PARAMS})
        self.plant = ArmPlant(model, params, np.asarray(q0, float), rng=rng)
        self.human = self._make_human(gp('human').value, list(gp('human_force_n').value),
                                      model.n_task, rng)

        self._state_pub = self.create_publisher(ArmState, 'arm/state', STREAM_QOS)
        self._force_pub = self.create_publisher(HumanForce, 'arm/human_force', STREAM_QOS)
        self._fault_pub = self.create_publisher(FaultStatus, 'arm/plant/faults', EVENT_QOS)
        self.create_subscription(ArmCommand, 'arm/command', self._on_command, CONTROL_QOS)

        self.tick = 0
        self.rejected_commands = 0
        self.nonfinite_count = 0
        self.last_sample: ArmSample | None = None
        self._start_stepping(self._state_pub)

    def make_limits(self, values: dict[str, Any]) -> GuardLimits:
        model = self.plant.model
        return joint_guard_limits(values, model.n_joints, True, model.n_task)

    # -- PlantNode hooks -------------------------------------------------------------------------
    def _sample_tick(self) -> int:
        return self.tick

    def _sample_time_s(self) -> float:
        return self.plant.time_s

    def _publish_sample(self) -> None:
        self._publish()

    def _guard_measurements(self) -> tuple[float, ...]:
        return self._measurements()

    def _measurements(self) -> tuple[float, ...]:
        s = self.last_sample
        if s is None:
            return tuple(0.0 for _ in self.safety.guard.limits.measurement_ranges)
        return (*(float(v) for v in s.joint_position_rad),
                *(float(v) for v in s.joint_velocity_rad_s), *(float(v) for v in s.force_n))

    @staticmethod
    def _make_human(kind: str, values: list[float], n_task: int,
                    rng: np.random.Generator) -> HumanForceModel:
        if kind == 'none':
            return ConstantForce([0.0] * n_task)
        if kind == 'constant':
            if len(values) != n_task:
                raise ValueError(f'human_force_n must have {n_task} entries, got {values!r}')
            return ConstantForce(values)
        if kind == 'random':
            return RandomForce(rng, n_task, scale_n=float(values[0]))
        raise ValueError(f"human must be 'none', 'constant' or 'random', got {kind!r}")

    def _checked_torque(self, msg: ArmCommand) -> np.ndarray:
        n = self.plant.model.n_joints
        tau = np.asarray(msg.joint_torque_nm, float)
        if tau.shape != (n,):
            self.rejected_commands += 1
            self._raise(FaultStatus.FAULT_OUT_OF_RANGE_COMMAND,
                        f'command with {tau.size} torques for {n} joints rejected')
            return np.zeros(n)
        if not np.all(np.isfinite(tau)):
            self.nonfinite_count += 1
            self._raise(FaultStatus.FAULT_NONFINITE_INPUT, 'non-finite torque command rejected')
            return np.zeros(n)
        return tau

    def _command(self, msg: ArmCommand) -> tuple[float, ...]:
        """The torques as received (the guard refuses a wrong size or non-finite values);
        ``_checked_torque`` counts and reports what is wrong with them."""
        self._checked_torque(msg)
        return tuple(float(v) for v in msg.joint_torque_nm)

    def _apply(self, command: tuple[float, ...]) -> None:
        self.plant.step(self.dt_s, np.asarray(command, float), self._force)
        self.tick += 1
        self._publish()

    # -- output --------------------------------------------------------------------------------
    def _publish(self) -> None:
        truth = self.plant.truth()
        x_now = truth.task_position_m
        self._force = self.human.force_n(self.plant.time_s, x_now, truth.task_velocity_m_s,
                                         x_now, np.zeros_like(x_now))
        sample = self.plant.sense(self._force)
        self.last_sample = sample
        stamp = self._now_stamp()
        self._clock_tick(stamp)
        force = HumanForce()
        force.header.stamp = stamp
        force.header.frame_id = 'arm_base'
        force.tick = self.tick
        force.force_n = [float(v) for v in sample.force_n]
        self._force_pub.publish(force)
        state = ArmState()
        state.header.stamp = stamp
        state.header.frame_id = 'arm_base'
        state.tick = self.tick
        state.joint_position_rad = [float(v) for v in sample.joint_position_rad]
        state.joint_velocity_rad_s = [float(v) for v in sample.joint_velocity_rad_s]
        state.task_position_m = [float(v) for v in sample.task_position_m]
        state.task_velocity_m_s = [float(v) for v in sample.task_velocity_m_s]
        state.fault_flags = self.latched_flags
        self._state_pub.publish(state)

    def _publish_faults(self, active: int = 0, text: str = '') -> None:
        g = self.safety.guard
        msg = FaultStatus()
        msg.header.stamp = self._now_stamp()
        msg.node_name = self.get_name()
        msg.fault_flags = active
        msg.latched_flags = self.latched_flags
        msg.estop = bool(g.stop_flags & FaultStatus.FAULT_ESTOP)
        msg.nonfinite_rejected_count = self.nonfinite_count
        msg.out_of_range_count = self.rejected_commands + g.rejected
        msg.stale_count = self.stale_count + self.lockstep_timeouts
        msg.message = text
        self._fault_pub.publish(msg)

    def shutdown(self) -> None:
        """Stop stepping (zero torque from here on)."""
        super().shutdown()


def main(args: list[str] | None = None) -> int:
    return run_node(ArmPlantNode, args, errors=(SafetyFileError, ValueError))


if __name__ == '__main__':
    main()
