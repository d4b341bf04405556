# SPDX-License-Identifier: Apache-2.0
"""Console-script entry points of the nodes (``ros2 run exo_plant_sim NAME``).

Importing this module installs the clean-stop handler (:mod:`exo_safety.signals`) before any
heavy import, so SIGINT / SIGTERM at any instant ends the node through its shutdown path with
exit code 0. Only console scripts import it; tests import the node modules directly.
"""

from __future__ import annotations

from exo_safety import signals

signals.install()


def ankle_plant() -> int:
    from exo_plant_sim.nodes.ankle_plant import main
    return int(main() or 0)


def canopen_drive() -> int:
    from exo_plant_sim.nodes.canopen_drive import main
    return int(main() or 0)


def arm_plant() -> int:
    from exo_plant_sim.nodes.arm_plant import main
    return int(main() or 0)


def knee_ankle_leg() -> int:
    from exo_plant_sim.nodes.leg_plant import main_knee_ankle
    return int(main_knee_ankle() or 0)


def hip_leg() -> int:
    from exo_plant_sim.nodes.leg_plant import main_hip
    return int(main_hip() or 0)
