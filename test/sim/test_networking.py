"""DDS discovery stays on this machine by default (docs/INTERFACES.md, Networking)."""

import os

from quad_sim import ros_common
from quad_sim.graph import node_env


def test_node_and_bringup_defaults_keep_discovery_on_localhost(monkeypatch):
    """Without the variable set, every node and every process quad_bringup starts gets
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; a user's own choice is kept."""
    monkeypatch.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE', raising=False)
    assert node_env(7)['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert node_env(7)['ROS_DOMAIN_ID'] == '7'
    ros_common.ensure_env()
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    assert node_env(None)['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    ros_common.ensure_env()
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
