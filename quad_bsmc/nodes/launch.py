"""
The console-script entry point of bsmc_controller: --help is answered from
quad_bsmc.nodes.controller_spec (specs, defaults, topics) without importing rclpy or starting
ROS; any other command line runs the node.
"""

from quad_sim.cli import answer_help, EXIT_OK


def bsmc_controller(args=None):
    """Run bsmc_controller (or print its --help)."""
    from quad_bsmc.nodes import controller_spec
    if answer_help(controller_spec.help_text, args):
        return EXIT_OK
    from quad_bsmc.nodes.controller import main
    return main(args)

