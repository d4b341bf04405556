# SPDX-License-Identifier: Apache-2.0
"""DriveSafety on a minimal drive node: read-only limits, arm/reset/estop services with reasons,
the /estop topic latches, DriveState (transient local) tells a late joiner the state."""

from __future__ import annotations

import pytest

pytest.importorskip('rclpy')

from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from exo_msgs.msg import FaultStatus  # noqa: E402
from exo_safety.drive import DriveSafety  # noqa: E402
from exo_safety.drive_client import (  # noqa: E402
    arm_drive,
    drive_states,
    estop_drive,
    live_armed_drives,
    reset_drive,
)
from exo_safety.guard import DriveState  # noqa: E402
from exo_safety.limits import SafetyFileError, ankle_guard_limits  # noqa: E402
from exo_safety.runtime import FaultLatch  # noqa: E402


class FakeDrive(FaultLatch, Node):
    def __init__(self, lockstep: bool = True, **kwargs: object) -> None:
        super().__init__('fake_drive', **kwargs)
        self.latched_flags = 0
        self.published: list[tuple[int, str]] = []
        self.safety = DriveSafety(self, 'ankle', '/exo', ankle_guard_limits, lockstep=lockstep,
                                  stamp=lambda: self.get_clock().now().to_msg())

    def _publish_faults(self, active: int = 0, text: str = '') -> None:
        self.published.append((active, text))


def test_limits_are_read_only(make_node) -> None:
    node = make_node(FakeDrive)
    res = node.set_parameters([Parameter('safety.max_motor_velocity_rad_s', value=1000.0)])
    assert not res[0].successful
    assert node.get_parameter('safety.max_motor_velocity_rad_s').value == 300.0
    assert node.safety.guard.limits.command_limits == (300.0,)


def test_launch_time_override_is_used_and_a_bad_one_refused(make_node, rclpy_context) -> None:
    node = make_node(FakeDrive, parameter_overrides=[
        Parameter('safety.max_motor_velocity_rad_s', value=120.0)])
    assert node.safety.guard.limits.command_limits == (120.0,)
    with pytest.raises(SafetyFileError, match='finite number > 0'):
        FakeDrive(context=rclpy_context, parameter_overrides=[
            Parameter('safety.max_motor_velocity_rad_s', value=-1.0)])
    with pytest.raises(SafetyFileError, match='command_timeout_s'):
        FakeDrive(context=rclpy_context, parameter_overrides=[
            Parameter('safety.command_timeout_s', value=30.0)])


def test_services_and_estop_topic(make_node, executor, spin_until) -> None:
    node = make_node(FakeDrive)
    client = make_node(Node, 'drive_test_client')
    assert drive_states(client, executor, wait_s=0.5)['fake_drive'].state == 0  # disarmed
    ok, text = arm_drive(client, executor)
    assert ok and text == 'armed'
    assert live_armed_drives(client, executor, wait_s=0.5) == ['fake_drive']
    # the e-stop topic (any node, e.g. torque_loop's e-stop service) latches at the drive
    pub = client.create_publisher(String, '/exo/estop', 10)
    assert spin_until(lambda: pub.get_subscription_count() >= 1)
    pub.publish(String(data='test e-stop'))
    assert spin_until(lambda: node.safety.guard.state is DriveState.STOPPED)
    assert node.safety.guard.stop_flags & FaultStatus.FAULT_ESTOP
    assert node.latched_flags & FaultStatus.FAULT_ESTOP
    assert 'test e-stop' in node.safety.guard.reason
    ok, text = arm_drive(client, executor)
    assert not ok and 'reset first' in text  # the refusal says why
    state = drive_states(client, executor, wait_s=0.5)['fake_drive']
    assert state.state == 2 and state.stop_flags & FaultStatus.FAULT_ESTOP and not state.armed
    ok, text = reset_drive(client, executor)
    assert ok and 'cleared' in text and node.latched_flags == 0
    assert node.safety.guard.state is DriveState.DISARMED
    assert live_armed_drives(client, executor, wait_s=0.5) == []
    assert arm_drive(client, executor)[0]
    ok, text = estop_drive(client, executor)
    assert ok and 'reset' in text and node.safety.guard.state is DriveState.STOPPED


def test_realtime_arm_refused_without_stream(make_node, executor) -> None:
    make_node(FakeDrive, lockstep=False)
    client = make_node(Node, 'drive_test_client_rt')
    ok, text = arm_drive(client, executor)
    assert not ok and 'no plausible motor command' in text


def test_missing_service_times_out_with_reason(make_node, executor) -> None:
    client = make_node(Node, 'drive_test_lonely')
    ok, text = arm_drive(client, executor, '/nowhere', timeout_s=0.3)
    assert not ok and 'not available' in text
