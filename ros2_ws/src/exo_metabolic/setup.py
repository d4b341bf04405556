# SPDX-License-Identifier: Apache-2.0

from setuptools import find_packages, setup

PACKAGE = 'exo_metabolic'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        # the node executables (`ros2 run`), hand-written: see exo_safety.signals.run_script
        ('lib/' + PACKAGE, [
            'scripts/metabolic_estimator',
            'scripts/hilo_optimizer',
            'scripts/respirometer_sim',
        ]),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='exo-control maintainers',
    maintainer_email='maintainers@exo-control.org',
    description=('Respirometer sources, breath-by-breath '
                 'metabolic estimator, human-in-the-loop optimizer.'),
    license='Apache-2.0',
    tests_require=['pytest'],
)
