# SPDX-License-Identifier: Apache-2.0
"""Console-script entry points of the nodes (``ros2 run exo_bringup NAME``).

Importing this module installs the clean-stop handler (:mod:`exo_safety.signals`) before any
heavy import, so SIGINT / SIGTERM at any instant ends the node through its shutdown path with
exit code 0. Only console scripts import it; tests import the node modules directly.
"""

from __future__ import annotations

from exo_safety import signals

signals.install()


def recorder() -> int:
    from exo_bringup.nodes.recorder import main
    return int(main() or 0)


def graph() -> int:
    from exo_bringup.graph import main
    return int(main() or 0)


def live_view() -> int:
    from exo_bringup.nodes.live_view import main
    return int(main() or 0)
