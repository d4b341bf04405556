# SPDX-License-Identifier: Apache-2.0
"""Console-script entry points of the nodes (``ros2 run exo_metabolic NAME``).

Importing this module installs the clean-stop handler (:mod:`exo_safety.signals`) before any
heavy import, so SIGINT / SIGTERM at any instant ends the node through its shutdown path with
exit code 0. Only console scripts import it; tests import the node modules directly.
"""

from __future__ import annotations

from exo_safety import signals

signals.install()


def metabolic_estimator() -> int:
    from exo_metabolic.nodes.metabolic_estimator import main
    return int(main() or 0)


def hilo_optimizer() -> int:
    from exo_metabolic.nodes.hilo_optimizer import main
    return int(main() or 0)


def respirometer_sim() -> int:
    from exo_metabolic.nodes.respirometer_sim import main
    return int(main() or 0)
