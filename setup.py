"""Install quad_bsmc as an ament_python package (pip install . or colcon build)."""

from glob import glob

from setuptools import setup

PACKAGE = 'quad_bsmc'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=['quad_sim', 'quad_sim.bag', 'quad_bsmc'],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', sorted(glob('config/*.yaml'))),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='quad_bsmc developers',
    maintainer_email='quad_bsmc@example.com',
    description='Quadrotor BSMC/SMC/BSC simulation, recording, analysis and GA tuning on ROS 2',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant_sim = quad_sim.plant_node:main',
            'bsmc_controller = quad_bsmc.controller_node:main',
            'trajectory_generator = quad_sim.trajectory_node:main',
            'bag_recorder = quad_sim.recorder_node:main',
            'quad_bringup = quad_sim.bringup:main',
            'quad_tune = quad_bsmc.tune:main',
            'quad_param = quad_bsmc.param_cli:main',
            'quad_bag_play = quad_sim.bag_play:main',
            'quad_analyze = quad_bsmc.analyze_cli:main',
        ],
    },
)
