# SPDX-License-Identifier: Apache-2.0
"""canopen_drive node in process: the full CANopen path against simulated slaves (simulate:=true).

Run inside the built workspace: ``./exo env -- python -m pytest <this file>``.
"""

from __future__ import annotations

import collections.abc
import math
import time

import pytest

rclpy = pytest.importorskip('rclpy')
exo_msgs = pytest.importorskip('exo_msgs.msg')

from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from exo_msgs.msg import AnkleSensors, FaultStatus, MotorCommand  # noqa: E402
from exo_plant_sim.drivers.cia402 import State  # noqa: E402
from exo_plant_sim.nodes.canopen_drive import CanopenDriveNode  # noqa: E402
from exo_safety.drive_client import arm_drive  # noqa: E402
from exo_safety.guard import DriveState as GuardState  # noqa: E402
from exo_safety.runtime import CONTROL_QOS  # noqa: E402


class Probe:
    """A controller stand-in: answers every sensor sample with a motor command."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.samples: list[AnkleSensors] = []
        self.faults: list[FaultStatus] = []
        self.command: float | None = 0.0
        self._pub = node.create_publisher(MotorCommand, '/exo/motor_command', CONTROL_QOS)
        node.create_subscription(AnkleSensors, '/exo/sensors', self._on_sample, CONTROL_QOS)
        node.create_subscription(FaultStatus, '/exo/plant/faults', self.faults.append, 10)

    def _on_sample(self, msg: AnkleSensors) -> None:
        self.samples.append(msg)
        if self.command is not None:
            self._pub.publish(MotorCommand(tick=msg.tick,
                                           desired_motor_velocity_rad_s=self.command))

    def last(self) -> AnkleSensors | None:
        return self.samples[-1] if self.samples else None


def arm_when_fresh(node: Node, executor: object, timeout_s: float = 20.0) -> tuple[bool, str]:
    """Arm through ``/exo/drive/arm``; real-time arming needs a fresh accepted command stream,
    so a refusal for that reason (a loaded machine) is retried until ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        ok, text = arm_drive(node, executor, '/exo')
        if ok or 'no plausible motor command' not in text or time.monotonic() > deadline:
            return ok, text
        executor.spin_once(timeout_sec=0.05)


@pytest.fixture
def rig_node(make_node: collections.abc.Callable[..., object]
             ) -> collections.abc.Iterator[tuple[CanopenDriveNode, Probe]]:
    # safety.command_timeout_s 0.2 s (default 20 ms): a loaded test machine must not trip the
    # stream watchdog while armed; the tests that trip it on purpose stop the probe
    node = make_node(CanopenDriveNode, parameter_overrides=[
        Parameter('simulate', value=True), Parameter('sim_seed', value=2),
        Parameter('heartbeat_timeout_s', value=0.5), Parameter('pdo_timeout_s', value=0.2),
        Parameter('response_timeout_s', value=0.002),
        Parameter('safety.command_timeout_s', value=0.2),
    ])
    probe = Probe(make_node(Node, 'canopen_probe'))
    try:
        yield node, probe
    finally:
        node.shutdown()


def test_node_drives_the_simulated_rig_once_armed(rig_node, executor, spin_until) -> None:
    node, probe = rig_node
    probe.command = 20.0
    # disarmed (it starts so): commands flow and are accepted, the motor stays at zero
    assert spin_until(lambda: node.safety.guard.accepted > 20, timeout_s=10.0)
    assert node.safety.guard.state is GuardState.DISARMED
    assert node.rig.drive.target_velocity_units == 0
    assert all(abs(m.motor_velocity_rad_s) < 1.0 for m in probe.samples)
    ok, text = arm_when_fresh(probe.node, executor)
    assert ok, text
    assert spin_until(lambda: probe.last() is not None
                      and probe.last().motor_velocity_rad_s > 15.0, timeout_s=10.0)
    ticks = [m.tick for m in probe.samples]
    assert ticks == sorted(ticks) and len(set(ticks)) == len(ticks)
    assert all(m.fault_flags == 0 for m in probe.samples[-10:])
    last = probe.last()
    assert math.isclose(last.pulley_velocity_rad_s, last.motor_velocity_rad_s / 5.0,
                        rel_tol=1e-9)


def test_stale_commands_latch_a_protective_stop(rig_node, executor, spin_until) -> None:
    node, probe = rig_node
    probe.command = 30.0
    ok, text = arm_when_fresh(probe.node, executor)
    assert ok, text
    assert spin_until(lambda: probe.last() is not None
                      and probe.last().motor_velocity_rad_s > 25.0, timeout_s=10.0)
    probe.command = None  # the controller dies
    assert spin_until(lambda: node.safety.guard.state is GuardState.STOPPED
                      and abs(probe.last().motor_velocity_rad_s) < 1.0, timeout_s=10.0)
    assert node.safety.guard.stop_flags & FaultStatus.FAULT_STALE_COMMAND
    assert node.latched_flags & FaultStatus.FAULT_STALE_COMMAND
    assert any(m.fault_flags & FaultStatus.FAULT_STALE_COMMAND for m in probe.samples)
    assert node.rig.drive.target_velocity_units == 0
    probe.command = 30.0  # it comes back: the stop stays latched until reset + arm
    n = len(probe.samples)
    assert spin_until(lambda: len(probe.samples) > n + 50, timeout_s=10.0)
    assert node.rig.drive.target_velocity_units == 0
    assert all(abs(m.motor_velocity_rad_s) < 1.0 for m in probe.samples[n:])
    ok, text = arm_drive(probe.node, executor, '/exo')
    assert not ok and 'reset first' in text


def test_nan_command_is_rejected(rig_node, executor, spin_until) -> None:
    node, probe = rig_node
    probe.command = 10.0
    ok, text = arm_when_fresh(probe.node, executor)
    assert ok, text
    assert spin_until(lambda: probe.last() is not None
                      and probe.last().motor_velocity_rad_s > 8.0, timeout_s=10.0)
    probe.command = float('nan')
    assert spin_until(lambda: node.safety.guard.rejected_by_flag.get(
        FaultStatus.FAULT_NONFINITE_INPUT, 0) > 10, timeout_s=10.0)
    assert spin_until(lambda: any(f.nonfinite_rejected_count > 0
                                  and f.latched_flags & FaultStatus.FAULT_NONFINITE_INPUT
                                  for f in probe.faults), timeout_s=10.0)
    # zero applies (not the last good command) and the refused stream ages into a stop
    assert spin_until(lambda: node.rig.drive.target_velocity_units == 0
                      and abs(probe.last().motor_velocity_rad_s) < 1.0, timeout_s=10.0)
    assert spin_until(lambda: node.safety.guard.state is GuardState.STOPPED, timeout_s=10.0)


def test_drive_fault_latches_and_reset_needs_arm(rig_node, executor, spin_until) -> None:
    node, probe = rig_node
    probe.command = 10.0
    ok, text = arm_when_fresh(probe.node, executor)
    assert ok, text
    assert spin_until(lambda: probe.last() is not None
                      and probe.last().motor_velocity_rad_s > 8.0, timeout_s=10.0)
    node.rig.drive.inject_fault()
    assert spin_until(lambda: probe.last().fault_flags & FaultStatus.FAULT_DRIVE, timeout_s=10.0)
    assert spin_until(lambda: any(f.latched_flags & FaultStatus.FAULT_DRIVE
                                  and 'EMCY' in f.message for f in probe.faults), timeout_s=10.0)
    assert node.safety.guard.state is GuardState.STOPPED
    assert node.safety.guard.stop_flags & FaultStatus.FAULT_DRIVE
    client = probe.node.create_client(Trigger, '/canopen_drive/reset_faults')
    assert spin_until(client.service_is_ready, timeout_s=10.0)
    future = client.call_async(Trigger.Request())
    assert spin_until(future.done, timeout_s=10.0)
    assert future.result().success
    # the drive is enabled again, but disarmed: the motor stays at zero until an arm request
    assert spin_until(lambda: node.device.state is State.OPERATION_ENABLED
                      and probe.last().fault_flags == 0, timeout_s=10.0)
    assert node.safety.guard.state is GuardState.DISARMED
    n = len(probe.samples)
    assert spin_until(lambda: len(probe.samples) > n + 50, timeout_s=10.0)
    assert all(abs(m.motor_velocity_rad_s) < 1.0 for m in probe.samples[n + 10:])
    ok, text = arm_when_fresh(probe.node, executor)
    assert ok, text
    assert spin_until(lambda: probe.last().fault_flags == 0
                      and probe.last().motor_velocity_rad_s > 8.0, timeout_s=10.0)
    assert node.device.state is State.OPERATION_ENABLED
