# SPDX-License-Identifier: Apache-2.0
"""Console-script entry points (``ros2 run exo_metabolic NAME``): the clean-stop handler of
:mod:`exo_safety.signals` is installed on import, before the node module is imported."""

from exo_safety import signals

signals.install()

metabolic_estimator = signals.lazy_main('exo_metabolic.nodes.metabolic_estimator:main')
hilo_optimizer = signals.lazy_main('exo_metabolic.nodes.hilo_optimizer:main')
respirometer_sim = signals.lazy_main('exo_metabolic.nodes.respirometer_sim:main')
