# SPDX-License-Identifier: Apache-2.0
"""Lab PC launch, in real time: the hip configuration.

    ros2 launch exo_bringup hip.launch.py [rate:=1000.0]

Nodes: hip_leg, torque_profile with generator admittance. ``ros2 launch exo_bringup hip.launch.py
--show-args`` lists the arguments; the nodes and their parameter files come from
:func:`exo_bringup.launch_specs.node_specs` ('hip').
"""

from exo_bringup.launch_actions import launch_description


def generate_launch_description():  # -> launch.LaunchDescription
    return launch_description('hip')
