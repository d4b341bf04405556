# SPDX-License-Identifier: Apache-2.0
"""Lab PC launch, in real time: the ankle graph on the real drive.

    ros2 launch exo_bringup ankle_drive.launch.py [interface:=socketcan channel:=can0]

Nodes: canopen_drive (CAN interface/channel as arguments; simulate:=true runs it on a virtual bus),
torque_profile, torque_loop. ``ros2 launch exo_bringup ankle_drive.launch.py --show-args`` lists
the arguments; the nodes and their parameter files come from
:func:`exo_bringup.launch_specs.node_specs` ('ankle_drive').
"""

from exo_bringup.launch_actions import launch_description


def generate_launch_description():  # -> launch.LaunchDescription
    return launch_description('ankle_drive')
