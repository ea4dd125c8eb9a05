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


def test_every_node_process_gets_the_package_fast_dds_profile(monkeypatch):
    """Every process quad_bringup starts (a user's --controller-cmd too, which may not call
    ensure_env) gets config/fastdds.xml as its Fast DDS profile; a user's own is kept."""
    from quad_sim.config import config_path, FASTDDS_PROFILE
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE', raising=False)
    profile = node_env(7)['FASTRTPS_DEFAULT_PROFILES_FILE']
    assert profile == config_path(FASTDDS_PROFILE) and os.path.isfile(profile)
    assert '<heartbeatPeriod>' in open(profile, encoding='utf-8').read()
    monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', '/mine.xml')
    assert node_env(7)['FASTRTPS_DEFAULT_PROFILES_FILE'] == '/mine.xml'
    ros_common.ensure_env()
    assert os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] == '/mine.xml'


def test_fast_dds_loads_the_package_profile_without_error(tmp_path):
    """A process that creates a node with config/fastdds.xml gets no XML parser error from
    Fast DDS (which would fall back to its defaults without a word to the caller: the
    30 initial announcements and the heartbeat period lost); the same profile with one bad
    value does get one, so the check can fail."""
    import subprocess
    import sys

    from quad_sim.config import config_path, FASTDDS_PROFILE
    from quad_sim.graph import node_env
    good = config_path(FASTDDS_PROFILE)
    text = open(good, encoding='utf-8').read()
    assert '<count>30</count>' in text
    bad = tmp_path / 'bad.xml'
    bad.write_text(text.replace('<count>30</count>', '<count>x</count>'), encoding='utf-8')
    code = ("import rclpy; rclpy.init(); n = rclpy.create_node('profile_probe'); "
            "n.destroy_node(); rclpy.shutdown(); print('node made')")

    def run(profile):
        env = dict(node_env(None), FASTRTPS_DEFAULT_PROFILES_FILE=str(profile))
        return subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                              text=True, timeout=120)
    ok, broken = run(good), run(bad)
    assert ok.returncode == 0 and 'node made' in ok.stdout
    assert 'XMLPARSER' not in ok.stdout + ok.stderr
    assert 'XMLPARSER' in broken.stdout + broken.stderr
