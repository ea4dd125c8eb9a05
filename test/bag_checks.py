"""
The contract every bag the tests make must keep, checked with readers we did not write.

- Every log time is simulation time (quad_sim.log_time): monotone within each topic in file
  order, and inside [0, last /clock + MAX_LEAD_NS]; a bag of a flight that finished
  (run_info.yaml has `steps`) ends at its last step exactly.
- Every per-step topic holds one message per step flown (the /clock count, and run_info's
  `steps` when the plant reported it); the answers to the last state (rotor_cmd, the applied
  rotor_speeds, ...) may be one short in a run stopped mid-step; beyond that only where a
  test says why (`slack`).

conftest.py applies check_bag to every bag under a test's tmp_path after the test, unless the
test is marked `bag_contract(skip=REASON)` (it breaks the contract on purpose) or relaxes it
with `bag_contract(slack=N, reason=REASON)`.
"""

import os

import yaml
from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader

from quad_sim.log_time import MAX_LEAD_NS

CLOCK = '/clock'
# one message per step: the plant's state outputs, and the answers to them (the controller's
# command and what the plant applied), which a run stopped mid-step leaves one behind
PLANT_STEP_TOPICS = ('/odom', '/disturbance')
ANSWER_TOPICS = ('/rotor_speeds',)
CONTROLLER_STEP_TOPICS = ('/rotor_cmd', '/attitude_reference', '/controller_state')
# what a controller of one's own (quad_bringup --controller-cmd, run_info.yaml names it) need
# not publish: recorded with no message at all in such a run, they are not counted
OPTIONAL_TOPICS = ('/attitude_reference', '/controller_state')
# the plant's true state: one per step when odometry is noisy or delayed, else none
TRUTH = '/ground_truth'


def bag_dirs(root):
    """Return every directory under root holding a .mcap file (a bag), sorted."""
    found = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = [d for d in dirnames if not d.startswith('.recover-')]
        if any(f.endswith('.mcap') for f in filenames):
            found.append(dirpath)
    return sorted(found)


def read_log_times(bag_dir):
    """
    Return {topic: [log times in file order]} of a bag, read by mcap's StreamReader (which
    also reads a file whose writer was killed, up to the cut).
    """
    times = {}
    for name in sorted(os.listdir(bag_dir)):
        if not name.endswith('.mcap'):
            continue
        topic_of = {}
        with open(os.path.join(bag_dir, name), 'rb') as f:
            try:
                for rec in StreamReader(f, validate_crcs=True).records:
                    if isinstance(rec, Channel):
                        topic_of[rec.id] = rec.topic
                        times.setdefault(rec.topic, [])
                    elif isinstance(rec, Message):
                        times[topic_of[rec.channel_id]].append(rec.log_time)
            except (EndOfFile, McapError):
                pass  # a truncated file: what came before the cut is what the bag holds
    return times


def check_bag(bag_dir, slack=0, controller_slack=None, counts=True):
    """
    Assert the bag contract (module docstring); return {topic: count}.

    :param slack: by how many messages a per-step topic may differ from the steps flown
    :param controller_slack: the same for the controller's topics, if other than slack
    :param counts: check the per-step counts (False: only the log times)
    """
    times = read_log_times(bag_dir)
    problems = []
    for topic, ts in times.items():
        back = [i for i in range(1, len(ts)) if ts[i] < ts[i - 1]]
        if back:
            i = back[0]
            problems.append(f'{topic}: log time goes back from {ts[i - 1]} to {ts[i]} ns')
        if ts and ts[0] < 0:
            problems.append(f'{topic}: negative log time {ts[0]}')
    n_of = {t: len(ts) for t, ts in times.items()}
    clock = times.get(CLOCK) or []
    info_path = os.path.join(bag_dir, 'run_info.yaml')
    info = {}
    if os.path.isfile(info_path):
        with open(info_path, encoding='utf-8') as f:
            info = yaml.safe_load(f) or {}
    if clock:
        end = max(clock)
        limit = end if 'steps' in info else end + MAX_LEAD_NS
        for topic, ts in times.items():
            if ts and max(ts) > limit:
                problems.append(f'{topic}: log time {max(ts) * 1e-9:.6f} s after the '
                                f'simulated span (last /clock {end * 1e-9:.6f} s)')
        steps = len(clock)
        if counts and 'steps' in info and info['steps'] != steps:
            problems.append(f'{CLOCK}: {steps} messages, the plant flew {info["steps"]} steps')
        ctrl_slack = slack if controller_slack is None else controller_slack
        topics = PLANT_STEP_TOPICS + ANSWER_TOPICS + CONTROLLER_STEP_TOPICS
        for topic in topics if counts else ():
            allowed = ctrl_slack if topic in CONTROLLER_STEP_TOPICS else slack
            behind = 0 if topic in PLANT_STEP_TOPICS or 'steps' in info else 1
            if topic in OPTIONAL_TOPICS and not n_of.get(topic) and 'controller_cmd' in info:
                continue
            if topic in n_of and not (steps - allowed - behind <= n_of[topic]
                                      <= steps + allowed):
                problems.append(f'{topic}: {n_of[topic]} messages for {steps} steps'
                                f'{f" (slack {allowed})" if allowed else ""}')
        if counts and n_of.get(TRUTH, 0) and abs(n_of[TRUTH] - steps) > slack:
            problems.append(f'{TRUTH}: {n_of[TRUTH]} messages for {steps} steps')
    assert not problems, f'{bag_dir}: ' + '; '.join(problems)
    return n_of
