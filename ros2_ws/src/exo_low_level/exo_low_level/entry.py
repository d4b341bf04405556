# SPDX-License-Identifier: Apache-2.0
"""Console-script entry points of the nodes (``ros2 run exo_low_level NAME``).

Importing this module installs the clean-stop handler (:mod:`exo_safety.signals`) before any
heavy import, so SIGINT / SIGTERM at any instant ends the node through its shutdown path with
exit code 0. Only console scripts import it; tests import the node modules directly.
"""

from __future__ import annotations

from exo_safety import signals

signals.install()


def torque_loop() -> int:
    from exo_low_level.nodes.torque_loop import main
    return int(main() or 0)


def arm_controller() -> int:
    from exo_low_level.nodes.arm_controller import main
    return int(main() or 0)
