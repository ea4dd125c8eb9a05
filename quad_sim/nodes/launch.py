"""
The console-script entry points of the quad_sim nodes. --help is answered from the node's
interface module (plant_spec, trajectory_spec, recorder_spec: specs, defaults, topics) without
importing rclpy or starting ROS; any other command line runs the node.
"""

import os

from quad_sim.cli import answer_help, EXIT_OK

# what a node's process gets in its environment, unless set there already: quad_bringup's
# processes (quad_sim.graph) and the commands below. trajectory_generator runs its kernels as
# plain Python, with no numba imported (quad_sim.jit): a few kernel calls a step, off the loop's
# path; a reference row costs 6.5 us so against 2.1 us compiled, while numba's import and CPU
# target cost a process 1.0 s of CPU before its first message, spent while the graph starts on
# 2 cores (measured 2026-12-25). The rows are the same to the bit
# (test/sim/test_trajectories.py).
PROCESS_ENV = {'trajectory_generator': {'NUMBA_DISABLE_JIT': '1'}}


def _environ(node):
    """Set the node's PROCESS_ENV, before any kernel module is imported."""
    for key, val in PROCESS_ENV.get(node, {}).items():
        os.environ.setdefault(key, val)


def plant_sim(args=None):
    """Run plant_sim (or print its --help)."""
    from quad_sim.nodes import plant_spec
    if answer_help(plant_spec.help_text, args):
        return EXIT_OK
    from quad_sim.nodes.plant import main
    return main(args)


def trajectory_generator(args=None):
    """Run trajectory_generator (or print its --help)."""
    _environ('trajectory_generator')
    from quad_sim.nodes import trajectory_spec
    if answer_help(trajectory_spec.help_text, args):
        return EXIT_OK
    from quad_sim.nodes.trajectory import main
    return main(args)


def bag_recorder(args=None):
    """Run bag_recorder (or print its --help)."""
    from quad_sim.nodes import recorder_spec
    if answer_help(recorder_spec.help_text, args):
        return EXIT_OK
    from quad_sim.nodes.recorder import main
    return main(args)

