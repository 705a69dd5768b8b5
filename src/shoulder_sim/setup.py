from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'shoulder_sim'

HERE = os.path.dirname(os.path.abspath(__file__))


def _files(pattern):
    """Files matching ``pattern`` (relative to this directory), sorted.

    Globbed at build time so files added later are installed without editing
    this file; the paths stay relative, as setuptools' data_files wants.
    """
    return sorted(glob(pattern, root_dir=HERE))


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', _files('config/*.yaml')),
        ('share/' + package_name + '/config/scenarios',
            _files('config/scenarios/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Hydraulic Shoulder Team',
    maintainer_email='shoulder-team@example.com',
    description=(
        'Simulated hydraulic plant, scenario bringup, bag recorder and report '
        'generation for the Hydraulic Shoulder.'
    ),
    license='Apache-2.0',
    # colcon picks its pytest runner from this (see colcon.meta as well).
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'plant = shoulder_sim.plant_node:main',
            'bringup = shoulder_sim.bringup:main',
            'compare = shoulder_sim.compare:main',
            'driver_template = shoulder_sim.driver_template:main',
            'report = shoulder_sim.report:main',
            'recorder = shoulder_sim.recorder_node:main',
            'fault_injector = shoulder_sim.fault_injector:main',
            'bench = shoulder_sim.bench:main',
        ],
    },
)
