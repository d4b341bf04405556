# SPDX-License-Identifier: Apache-2.0
"""Console-script entry points (``ros2 run exo_bringup NAME``): the clean-stop handler of
:mod:`exo_safety.signals` is installed on import, before the node module is imported."""

from exo_safety import signals

signals.install()

recorder = signals.lazy_main('exo_bringup.nodes.recorder:main')
graph = signals.lazy_main('exo_bringup.graph:main')
live_view = signals.lazy_main('exo_bringup.nodes.live_view:main')
