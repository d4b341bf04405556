# SPDX-License-Identifier: Apache-2.0

from setuptools import find_packages, setup

PACKAGE = 'exo_plant_sim'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['data/*.eds']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='exo-control maintainers',
    maintainer_email='maintainers@exo-control.org',
    description=('Simulated ankle exoskeleton plant, simulated walking human '
                 'and sensors; arm plant; real drive drivers.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'ankle_plant = exo_plant_sim.entry:ankle_plant',
            'canopen_drive = exo_plant_sim.entry:canopen_drive',
            'arm_plant = exo_plant_sim.entry:arm_plant',
            'knee_ankle_leg = exo_plant_sim.entry:knee_ankle_leg',
            'hip_leg = exo_plant_sim.entry:hip_leg',
        ],
    },
)
