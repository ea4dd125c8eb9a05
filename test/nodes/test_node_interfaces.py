"""The interface modules the nodes' --help is generated from (plant_spec, trajectory_spec,
recorder_spec, controller_spec) say what the nodes really declare: each node is created
in-process and its parameters, publishers and subscriptions (names and types, from rclpy's
graph API) are compared with the module's specs and topics."""

import time

import pytest
import rclpy
from rclpy.parameter import Parameter

# every rclpy node has these; they are not the node's interface
IMPLICIT = {('publishes', '/rosout'), ('publishes', '/parameter_events')}
IMPLICIT_PARAMETERS = {'use_sim_time', 'start_type_description_service'}


def _make(node, ctx, tmp_path):
    """Return (node object, interface module) of a node name."""
    if node == 'plant_sim':
        from quad_sim.nodes import plant_spec
        from quad_sim.nodes.plant import PlantNode
        # noise on, so that ground_truth is published as well
        return PlantNode(context=ctx, parameter_overrides=[
            Parameter('odom_noise.pos_std', value=0.01)]), plant_spec, \
            plant_spec.PLANT_NODE_SPECS
    if node == 'trajectory_generator':
        from quad_sim.nodes import trajectory_spec
        from quad_sim.nodes.trajectory import TrajectoryNode
        return TrajectoryNode(context=ctx), trajectory_spec, trajectory_spec.TRAJ_SPECS
    if node == 'bag_recorder':
        from quad_sim.nodes import recorder_spec
        from quad_sim.nodes.recorder import RecorderNode
        return RecorderNode(context=ctx, parameter_overrides=[
            Parameter('bag_path', value=str(tmp_path / 'bag'))]), recorder_spec, \
            recorder_spec.REC_SPECS
    from quad_bsmc.nodes import controller_spec
    from quad_bsmc.nodes.controller import ControllerNode
    return ControllerNode(context=ctx), controller_spec, controller_spec.NODE_SPECS


def _full(name):
    return name if name.startswith('/') else '/' + name


@pytest.mark.parametrize('node', ['plant_sim', 'trajectory_generator', 'bag_recorder',
                                  'bsmc_controller'])
def test_interface_module_matches_the_node(node, tmp_path):
    """Declared parameters (but rclpy's own) == the specs, in order; {(direction, topic,
    type)} of the node in the graph == the module's topics (rclpy's own /rosout and
    /parameter_events publishers aside)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    obj = None
    try:
        obj, spec, specs = _make(node, ctx, tmp_path)
        topics = spec.TOPICS
        declared = [n for n in obj._parameters if n not in IMPLICIT_PARAMETERS]
        assert declared == [s.name for s in specs]
        want = {(t.direction, _full(t.name), t.type) for t in topics}
        got = set()
        end = time.monotonic() + 10.0
        while got != want and time.monotonic() < end:
            pubs = obj.get_publisher_names_and_types_by_node(obj.get_name(), '/')
            subs = obj.get_subscriber_names_and_types_by_node(obj.get_name(), '/')
            got = ({('publishes', n, t) for n, ts in pubs for t in ts}
                   | {('subscribes', n, t) for n, ts in subs for t in ts})
            got = {g for g in got if g[:2] not in IMPLICIT}
            time.sleep(0.05)
        assert got == want
        assert len(want) == len(topics)   # no topic listed twice
    finally:
        if obj is not None:
            if node == 'bag_recorder':
                obj.writer.close()
            obj.destroy_node()
        rclpy.shutdown(context=ctx)
