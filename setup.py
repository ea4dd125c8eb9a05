"""Install quad_bsmc as an ament_python package (pip install . or colcon build)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'quad_bsmc'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=['quad_sim', 'quad_sim.*', 'quad_bsmc', 'quad_bsmc.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', sorted(glob('config/*.yaml') + glob('config/*.xml'))),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='quad_bsmc developers',
    maintainer_email='quad_bsmc@example.com',
    description='Quadrotor BSMC/SMC/BSC simulation, recording, analysis and GA tuning on ROS 2',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant_sim = quad_sim.nodes.launch:plant_sim',
            'bsmc_controller = quad_bsmc.nodes.launch:bsmc_controller',
            'trajectory_generator = quad_sim.nodes.launch:trajectory_generator',
            'bag_recorder = quad_sim.nodes.launch:bag_recorder',
            'quad_bringup = quad_bsmc.apps.bringup:run',
            'quad_tune = quad_bsmc.apps.tune:main',
            'quad_param = quad_sim.apps.param:main',
            'quad_topic = quad_sim.apps.topic:main',
            'quad_bag_play = quad_sim.apps.bag_play:main',
            'quad_analyze = quad_bsmc.apps.analyze:main',
            'quad_sweep = quad_bsmc.apps.sweep:main',
        ],
    },
)
