"""
The console-script entry points of the quad_sim nodes. --help is answered from the node's
interface module (plant_spec, trajectory_spec, recorder_spec: specs, defaults, topics) without
importing rclpy or starting ROS; any other command line runs the node.
"""

from quad_sim.cli import answer_help, EXIT_OK


def plant_sim(args=None):
    """Run plant_sim (or print its --help)."""
    from quad_sim.nodes import plant_spec
    if answer_help(plant_spec.help_text, args):
        return EXIT_OK
    from quad_sim.nodes.plant import main
    return main(args)


def trajectory_generator(args=None):
    """Run trajectory_generator (or print its --help)."""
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

