# SPDX-License-Identifier: Apache-2.0
"""Lab PC launch, in real time: human-in-the-loop optimization on the simulated plant.

    ros2 launch exo_bringup hilo_sim.launch.py [bag:=bags/hilo1]

Nodes: the ankle_sim nodes + respirometer_sim, metabolic_estimator, hilo_optimizer. ``ros2 launch
exo_bringup hilo_sim.launch.py --show-args`` lists the arguments; the nodes and their parameter
files come from :func:`exo_bringup.launch_specs.node_specs` ('hilo_sim').
"""

from exo_bringup.launch_actions import launch_description


def generate_launch_description():  # -> launch.LaunchDescription
    return launch_description('hilo_sim')
