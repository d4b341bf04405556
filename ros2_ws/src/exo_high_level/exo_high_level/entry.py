# SPDX-License-Identifier: Apache-2.0
"""Console-script entry points (``ros2 run exo_high_level NAME``): the clean-stop handler of
:mod:`exo_safety.signals` is installed on import, before the node module is imported."""

from exo_safety import signals

signals.install()

torque_profile = signals.lazy_main('exo_high_level.nodes.torque_profile:main')
