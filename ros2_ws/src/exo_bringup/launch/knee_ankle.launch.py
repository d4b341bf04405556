# SPDX-License-Identifier: Apache-2.0
"""Lab PC launch, in real time: the knee-ankle configuration.

    ros2 launch exo_bringup knee_ankle.launch.py [bag:=bags/knee1]

Nodes: knee_ankle_leg, torque_profile with generator energy_shaping. ``ros2 launch exo_bringup
knee_ankle.launch.py --show-args`` lists the arguments; the nodes and their parameter files come
from :func:`exo_bringup.launch_specs.node_specs` ('knee_ankle').
"""

from exo_bringup.launch_actions import launch_description


def generate_launch_description():  # -> launch.LaunchDescription
    return launch_description('knee_ankle')
