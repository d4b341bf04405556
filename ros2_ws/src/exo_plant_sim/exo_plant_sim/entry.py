# SPDX-License-Identifier: Apache-2.0
"""Console-script entry points (``ros2 run exo_plant_sim NAME``): the clean-stop handler of
:mod:`exo_safety.signals` is installed on import, before the node module is imported."""

from exo_safety import signals

signals.install()

ankle_plant = signals.lazy_main('exo_plant_sim.nodes.ankle_plant:main')
canopen_drive = signals.lazy_main('exo_plant_sim.nodes.canopen_drive:main')
arm_plant = signals.lazy_main('exo_plant_sim.nodes.arm_plant:main')
knee_ankle_leg = signals.lazy_main('exo_plant_sim.nodes.leg_plant:main_knee_ankle')
hip_leg = signals.lazy_main('exo_plant_sim.nodes.leg_plant:main_hip')
