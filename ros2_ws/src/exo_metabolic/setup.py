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
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='exo-control maintainers',
    maintainer_email='maintainers@exo-control.org',
    description=('Respirometer sources, breath-by-breath '
                 'metabolic estimator, human-in-the-loop optimizer.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'metabolic_estimator = exo_metabolic.entry:metabolic_estimator',
            'hilo_optimizer = exo_metabolic.entry:hilo_optimizer',
            'respirometer_sim = exo_metabolic.entry:respirometer_sim',
        ],
    },
)
