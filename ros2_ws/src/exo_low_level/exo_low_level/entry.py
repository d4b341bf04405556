# SPDX-License-Identifier: Apache-2.0
"""Console-script entry points (``ros2 run exo_low_level NAME``): the clean-stop handler of
:mod:`exo_safety.signals` is installed on import, before the node module is imported."""

from exo_safety import signals

signals.install()

torque_loop = signals.lazy_main('exo_low_level.nodes.torque_loop:main')
arm_controller = signals.lazy_main('exo_low_level.nodes.arm_controller:main')
