# SPDX-License-Identifier: Apache-2.0
"""Lab PC launch, in real time: the rehabilitation arm.

    ros2 launch exo_bringup arm.launch.py [bag:=bags/arm1]

Nodes: arm_plant, arm_controller. ``ros2 launch exo_bringup arm.launch.py --show-args`` lists the
arguments; the nodes and their parameter files come from
:func:`exo_bringup.launch_specs.node_specs` ('arm').
"""

from exo_bringup.launch_actions import launch_description


def generate_launch_description():  # -> launch.LaunchDescription
    return launch_description('arm')
