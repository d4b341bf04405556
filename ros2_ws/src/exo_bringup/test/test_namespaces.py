# SPDX-License-Identifier: Apache-2.0
"""Two ankle graphs side by side on one domain, separated only by their namespaces (every node
topic and service name is relative): each loop closes on its own plant, arming and e-stop reach
only their own drive."""

from __future__ import annotations

import pytest
from rclpy.parameter import Parameter

RATE = 100.0


@pytest.fixture
def two_graphs(make_node):
    from exo_high_level.nodes.torque_profile import TorqueProfileNode
    from exo_low_level.nodes.torque_loop import TorqueLoopNode
    from exo_plant_sim.nodes.ankle_plant import AnklePlantNode
    # a generous stream timeout: the test machine may be loaded (the limit is not under test)
    rate = [Parameter('rate_hz', value=RATE), Parameter('safety.command_timeout_s', value=0.5)]
    graphs = {}
    for ns in ('left', 'right'):
        graphs[ns] = {
            'plant': make_node(AnklePlantNode, namespace=ns, parameter_overrides=[
                *rate, Parameter('mode', value='realtime'),
                Parameter('publish_ground_truth', value=False),
                Parameter('seed', value=1 if ns == 'left' else 2)]),
            'high': make_node(TorqueProfileNode, namespace=ns, parameter_overrides=rate),
            'low': make_node(TorqueLoopNode, namespace=ns, parameter_overrides=rate),
        }
    return graphs


def test_namespaced_graphs_are_separate(two_graphs, make_node, executor, spin_until) -> None:
    from rclpy.node import Node

    from exo_msgs.msg import MotorCommand
    from exo_safety.drive_client import arm_drive, call_trigger
    from exo_safety.guard import DriveState
    left, right = two_graphs['left'], two_graphs['right']
    assert left['plant']._sensor_pub.topic_name == '/left/exo/sensors'
    assert right['low']._cmd_pub.topic_name == '/right/exo/motor_command'
    client = make_node(Node, 'ns_client')
    seen: dict[str, list[int]] = {'left': [], 'right': []}
    for ns in seen:
        client.create_subscription(MotorCommand, f'/{ns}/exo/motor_command',
                                   lambda m, ns=ns: seen[ns].append(m.tick), 100)
    # both loops close on their own plant (commands answer that plant's ticks)
    assert spin_until(lambda: left['plant'].safety.guard.accepted > 3
                      and right['plant'].safety.guard.accepted > 3, timeout_s=30.0)
    assert left['low'].commands > 0 and right['low'].commands > 0
    # arming one namespace arms only that drive
    ok, text = arm_drive(client, executor, '/left/exo')
    assert ok, text
    assert left['plant'].safety.guard.state is DriveState.ARMED
    assert right['plant'].safety.guard.state is DriveState.DISARMED
    # an e-stop on the left reaches only the left drive
    ok, _ = call_trigger(client, executor, '/left/exo/drive/estop')
    assert ok
    assert left['plant'].safety.guard.state is DriveState.STOPPED
    assert right['plant'].safety.guard.state is DriveState.DISARMED
    ok, text = arm_drive(client, executor, '/right/exo')
    assert ok, text
    assert spin_until(lambda: len(seen['right']) > 5)
    assert right['plant'].safety.guard.state is DriveState.ARMED
    assert left['plant'].safety.guard.state is DriveState.STOPPED
