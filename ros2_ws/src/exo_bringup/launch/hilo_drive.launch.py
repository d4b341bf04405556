# SPDX-License-Identifier: Apache-2.0
"""Lab PC launch, in real time: human-in-the-loop optimization on the real drive.

    ros2 launch exo_bringup hilo_drive.launch.py [channel:=can0]

Nodes: the ankle_drive nodes + respirometer_sim, metabolic_estimator, hilo_optimizer. ``ros2 launch
exo_bringup hilo_drive.launch.py --show-args`` lists the arguments; the nodes and their parameter
files come from :func:`exo_bringup.launch_specs.node_specs` ('hilo_drive').
"""

from exo_bringup.launch_actions import launch_description


def generate_launch_description():  # -> launch.LaunchDescription
    return launch_description('hilo_drive')
