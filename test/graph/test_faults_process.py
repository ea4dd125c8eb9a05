"""
Faults injected into the real processes (issue 6, items 2, 4 and 7): what the user sees.

Each test starts the installed .venv/bin/quad_bringup (its own ROS domain, its bag under
tmp_path), waits until the flight is under way (odometry in the bag's complete chunks), injects
one fault (a signal to a node or to quad_bringup, a file-size limit, an unusable bag folder)
and checks the exit code and the one line quad_bringup prints, that the bag is readable by
rosbags (a reader we did not write) and by quad_bsmc.analysis.load_run and holds the run up to
the fault, that no process of the run is left and that no Fast DDS shared-memory file the run
created is left in /dev/shm. Figures (time to stop, simulated time lost) are printed (-s).
"""

import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import yaml

from procs import alive, children_of, processes_of_run, read_bytes as _read

from quad_sim import graph, realtime, recording
from quad_sim.bag import BagError, BagReader
from quad_sim.cli import UsageError
from quad_sim.config import config_dir, defaults, PLANT_SPECS

pytestmark = pytest.mark.timeout(240)

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BRINGUP = os.path.join(os.path.dirname(sys.executable), 'quad_bringup')
SHM = '/dev/shm'
DT = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))['plant.dt']  # [s]
FLIGHT_S = 8.0            # [s] simulated: long enough to be still flying at the injection
UNDER_WAY_S = 1.0         # [s] simulated odometry in complete chunks before the injection
START_TIMEOUT = 120.0     # [s] wall: start-up, discovery settle, first chunks
STOP_TIMEOUT = 60.0       # [s] wall: quad_bringup exits after the fault (it allows 15 s per node)
STEP_TOPICS = ('/odom', '/rotor_cmd', '/rotor_speeds')
PLANT_STOPPED = re.compile(r'\[plant_sim\]: stopped at t = ([0-9.]+) s')
FAILSAFE = re.compile(r'\[plant_sim\]: failsafe at t = ([0-9.]+) s: no rotor_cmd for .* '
                      r'descending')
HOVER_HOLD = re.compile(r'\[plant_sim\]: failsafe at t = ([0-9.]+) s: no rotor_cmd for .* '
                        r'holding hover thrust')


def domain(offset):
    """Return the ROS domain of the test numbered offset (domains.py: held by nobody else)."""
    import domains
    return domains.named(('faults_process', offset))


# -- processes and shared memory ----------------------------------------------------------

def is_dds_file(name):
    """Return True for a Fast DDS shared-memory file name."""
    return name.startswith('fastrtps_') or name.startswith('sem.fastrtps_')


def dds_files():
    """Return the set of Fast DDS files in /dev/shm."""
    try:
        return {n for n in os.listdir(SHM) if is_dds_file(n)}
    except OSError:
        return set()


def dds_files_used_by(pids):
    """Return the Fast DDS files in /dev/shm that the processes map or hold open."""
    used = set()
    for pid in pids:
        maps = _read(f'/proc/{pid}/maps') or b''
        for line in maps.decode(errors='replace').splitlines():
            if f'{SHM}/' in line:
                used.add(line.split(f'{SHM}/', 1)[1].split()[0])
        try:
            fds = os.listdir(f'/proc/{pid}/fd')
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(f'/proc/{pid}/fd/{fd}')
            except OSError:
                continue
            if target.startswith(f'{SHM}/'):
                used.add(target[len(SHM) + 1:])
    return {n for n in used if is_dds_file(n)}


def file_ids(names):
    """Return {name: inode} of those Fast DDS files in /dev/shm that exist: a file another run
    made under a name ours gave back is another file (another inode), not ours."""
    out = {}
    for n in names:
        try:
            out[n] = os.stat(os.path.join(SHM, n)).st_ino
        except OSError:
            pass
    return out


def all_pids():
    """Return every pid on the machine."""
    return [int(d) for d in os.listdir('/proc') if d.isdigit()]


class Run:
    """One quad_bringup process with its output collected, its children and their files."""

    def __init__(self, tmp_path, dom, *extra, duration=FLIGHT_S, preexec_fn=None, env=None):
        """Start quad_bringup (lockstep circle unless extra says otherwise)."""
        self.dom = dom
        self.marker = str(tmp_path)
        self.bag = os.path.join(str(tmp_path), 'run')
        self.shm_before = file_ids(dds_files())
        self.env = dict(os.environ if env is None else env)
        self.env.update(ROS_DOMAIN_ID=str(dom), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                        PYTHONUNBUFFERED='1')
        self.env.setdefault('NUMBA_CACHE_DIR', os.path.join(REPO, '.numba_cache'))
        cmd = [BRINGUP, '--scenario', 'circle', '--duration', str(duration), '--bag-dir',
               str(tmp_path), '--bag-name', 'run', '--domain-id', str(dom), *extra]
        self.t0 = time.monotonic()
        self.p = subprocess.Popen(cmd, env=self.env, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True, preexec_fn=preexec_fn)
        self.out, self.err = [], []
        self.kids = {}
        self.shm_used = set()
        self.shm_ids = {}         # name -> inode of the files this run was seen using
        self._pumps = [threading.Thread(target=self._pump, args=(s, dst), daemon=True)
                       for s, dst in ((self.p.stdout, self.out), (self.p.stderr, self.err))]
        for th in self._pumps:
            th.start()

    @staticmethod
    def _pump(stream, dst):
        for line in stream:
            dst.append(line.rstrip('\n'))

    def note(self):
        """Remember the node processes and the shared-memory files they use."""
        for pid, cmd in children_of(self.p.pid).items():
            if self.marker in cmd:
                self.kids[pid] = cmd
        used = dds_files_used_by([p for p in self.kids if alive(p)])
        self.shm_ids.update(file_ids(used - self.shm_used))
        self.shm_used |= used

    def node_pid(self, module):
        """Return the pid of the node process running the given module."""
        self.note()
        pids = [p for p, c in self.kids.items() if f'-m {module} ' in c and alive(p)]
        assert len(pids) == 1, (module, self.kids)
        return pids[0]

    def signal_node(self, module, sig):
        """Send sig to the node running module, wait for quad_bringup; return (exit code, wall
        seconds from the signal to bringup's exit, bringup's output)."""
        pid = self.node_pid(module)
        t0 = time.monotonic()
        os.kill(pid, sig)
        rc = self.wait()
        return rc, time.monotonic() - t0, self.text()

    def progress(self, topic='/odom'):
        """Return the messages of topic in the complete chunks of the live bag (0 if none)."""
        try:
            return BagReader(self.bag, recover=True).counts.get(topic, 0)
        except (BagError, OSError):
            return 0

    def wait_under_way(self, sim_s=UNDER_WAY_S, topic='/odom', timeout=START_TIMEOUT):
        """Wait until the bag holds sim_s [s] of topic; return the count."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.note()
            n = self.progress(topic)
            if n * DT >= sim_s:
                return n
            assert self.p.poll() is None, self.text()
            time.sleep(0.2)
        raise AssertionError(f'no {sim_s} s of {topic} within {timeout} s: {self.text()}')

    def wait(self, timeout=STOP_TIMEOUT):
        """Wait for quad_bringup to exit, noting its nodes meanwhile; return its exit code."""
        end = time.monotonic() + timeout
        while self.p.poll() is None and time.monotonic() < end:
            self.note()
            time.sleep(0.1)
        rc = self.p.wait(timeout=max(end - time.monotonic(), 0.1))
        for th in self._pumps:
            th.join(timeout=10.0)
        return rc

    def text(self):
        """Return what quad_bringup printed (stderr then stdout)."""
        return '\n'.join(self.err + self.out)

    def left_running(self):
        """Return the processes of this run that are still alive."""
        left = {pid for pid in self.kids if alive(pid)}
        left |= {pid for pid, _ in processes_of_run(self.dom, self.marker)}
        if alive(self.p.pid) and self.p.poll() is None:
            left.add(self.p.pid)
        return sorted(left)

    def leaked_shm(self):
        """Return the Fast DDS files the run used that it created and left unused (a port's
        lock file and semaphore are in use while the port is: other runs on the machine may
        have taken a port number ours gave back, and a file made under that name since then is
        theirs, not ours: files are told apart by inode; a failure in proof run 2 at 1230803
        was another run's fastrtps_port7001)."""
        now = file_ids(dds_files())
        mine = {n for n, ino in self.shm_ids.items()
                if now.get(n) == ino and self.shm_before.get(n) != ino}
        used = dds_files_used_by(all_pids())
        used |= {f'{n}_el' for n in used} | {f'sem.{n}_mutex' for n in used}
        return sorted(mine - used)

    def kill(self):
        """Kill whatever of this run still runs (cleanup)."""
        for pid in set(self.kids) | {p for p, _ in processes_of_run(self.dom, self.marker)}:
            for sig in (signal.SIGCONT, signal.SIGKILL):
                try:
                    os.kill(pid, sig)
                except OSError:
                    pass
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait(timeout=30)


def plant_stopped_at(run):
    """Return the simulated time [s] plant_sim logged when it was stopped."""
    hits = [float(m.group(1)) for ln in run.err for m in [PLANT_STOPPED.search(ln)] if m]
    assert hits, run.text()
    return hits[-1]


# -- bags ---------------------------------------------------------------------------------

def rosbags_counts(bag):
    """Read every message with rosbags; return ({topic: counted}, {topic: metadata count},
    {topic: sorted log times [ns]} of the per-step topics)."""
    from rosbags.rosbag2 import Reader
    counted, stamps = {}, {t: [] for t in STEP_TOPICS}
    with Reader(bag) as reader:
        meta = {c.topic: c.msgcount for c in reader.connections}
        for conn, t, _ in reader.messages():
            counted[conn.topic] = counted.get(conn.topic, 0) + 1
            if conn.topic in stamps:
                stamps[conn.topic].append(t)
    return counted, meta, {k: np.sort(np.array(v)) for k, v in stamps.items()}


def metadata_counts(bag):
    """Return {topic: message_count} of metadata.yaml."""
    with open(os.path.join(bag, 'metadata.yaml'), encoding='utf-8') as f:
        info = yaml.safe_load(f)['rosbag2_bagfile_information']
    return {t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']}


CHUNK_SKEW_S = 0.1  # [s] how far apart the per-step topics may end in a bag cut at a chunk
RESEND_S = 3.0      # [s] wall: Fast DDS's default heartbeat period of a reliable writer
MAX_LOCKSTEP_RATE = 3.0  # [-] simulated s per wall s a lockstep run reaches here (1.8 measured)


def check_steps(stamps, recovered=False, frozen_controller=False, killed_controller=False):
    """Check the per-step topics: every step from 0 on once, and the counts of a cut
    anywhere in a step (odom of step k, then rotor_cmd k, then rotor_speeds k) or, in a bag
    recovered up to its last complete chunk, ends within CHUNK_SKEW_S (the recorder takes the
    topics in bursts); return the number of applied steps. A controller frozen (SIGSTOP)
    right after its last command reached the plant may never deliver it to the recorder: one
    rotor_cmd fewer is then allowed. A controller killed mid-run loses with it what it had
    published and the recorder had not received yet: up to RESEND_S on a loaded machine."""
    n = len(stamps['/rotor_speeds'])
    counts = {t: len(v) for t, v in stamps.items()}
    for topic in STEP_TOPICS:
        k = len(stamps[topic])
        assert np.array_equal(stamps[topic], np.arange(k) * int(round(DT * 1e9))), topic
    if recovered:
        skew = CHUNK_SKEW_S + RESEND_S * MAX_LOCKSTEP_RATE  # [s] simulated, see RESEND_S
        assert max(counts.values()) - min(counts.values()) <= skew / DT, counts
    else:
        lag = int(RESEND_S * MAX_LOCKSTEP_RATE / DT) if killed_controller else 0
        assert (n - frozen_controller - lag <= counts['/rotor_cmd'] <= counts['/odom'] <= n + 1
                ), counts
    return n


def check_complete_bag(bag, recovered=False, frozen_controller=False, killed_controller=False):
    """A closed (or recovered) bag: metadata.yaml, rosbags reads every message, the counts
    agree with metadata.yaml, the per-step topics are whole; return the number of applied
    steps."""
    assert os.path.isfile(os.path.join(bag, 'metadata.yaml'))
    counted, meta, stamps = rosbags_counts(bag)
    declared = metadata_counts(bag)
    assert {t: c for t, c in declared.items() if c} == counted
    assert {t: c for t, c in meta.items() if c} == counted
    return check_steps(stamps, recovered, frozen_controller, killed_controller)


def check_nothing_left(run):
    """No process of the run and no shared-memory file it created is left."""
    deadline = time.monotonic() + 10.0
    while run.left_running() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert run.left_running() == [], run.left_running()
    assert run.shm_used, 'the run was never seen using shared memory'
    leaked = run.leaked_shm()
    assert leaked == [], leaked


def report(name, **figures):
    """Print the measured figures of a test (pytest -s shows them)."""
    print(f'\n[{name}] ' + ', '.join(f'{k} {v}' for k, v in figures.items()))


# -- 1. a controller killed in lockstep ---------------------------------------------------

@pytest.mark.bag_contract(slack=1, controller_slack=int(RESEND_S * MAX_LOCKSTEP_RATE / DT),
                          reason='the plant stops one state after the kill; the controller '
                          'loses with it what the recorder had not received yet')
def test_controller_killed_mid_flight_stops_the_run(tmp_path):
    """Given a lockstep flight under way, when bsmc_controller is SIGKILLed, then
    quad_bringup names it, stops every other process and exits 1 within STOP_TIMEOUT; no
    process or shared-memory file of the run is left (bringup removes the killed node's);
    the bag is closed and holds every step up to the kill."""
    run = Run(tmp_path, domain(0))
    try:
        seen = run.wait_under_way()
        rc, t_stop, text = run.signal_node('quad_bsmc.nodes.controller', signal.SIGKILL)
        assert rc == 1, text
        assert 'quad_bringup: bsmc_controller was killed by SIGKILL; stopped every node' \
            in text
        assert 'Traceback' not in text
        check_nothing_left(run)
        n = check_complete_bag(run.bag, killed_controller=True)
        assert n >= seen - 1
        assert plant_stopped_at(run) == pytest.approx(n * DT, abs=1e-9)
        from quad_bsmc.analysis import load_run
        data = load_run(run.bag)
        # load_run keeps the steps that also have the controller's attitude_reference: what
        # the controller had published but not yet delivered when it was killed is missing,
        # and it says so
        k = len(data.t)
        assert np.allclose(data.t, np.arange(k) * DT) and np.all(np.isfinite(data.meas))
        assert 0 <= (n - k) * DT <= 1.0 + RESEND_S * MAX_LOCKSTEP_RATE
        lost = rosbags_counts(run.bag)[0]['/odom'] - k   # states the controller never answered
        assert lost >= 1 and data.warning == (
            f'{lost} odometry steps without the controller topics of the same stamp are not '
            f'analysed ({lost} after t = {data.t[-1]:.3f} s)'), data.warning
        counted = rosbags_counts(run.bag)[0]
        with open(os.path.join(run.bag, 'run_info.yaml'), encoding='utf-8') as f:
            info = yaml.safe_load(f)
        report('controller SIGKILL', exit=rc, stop_wall_s=round(t_stop, 2),
               steps_in_bag=n, seen_before_kill=seen, load_run_steps=k,
               counts={t.lstrip('/'): c for t, c in counted.items()},
               shm_removed=len(info.get('shm_files_removed', [])))
        assert t_stop < STOP_TIMEOUT
    finally:
        run.kill()


# -- 2. SIGTERM / SIGINT to quad_bringup --------------------------------------------------

@pytest.mark.bag_contract(slack=1, reason='the state published when the signal came is not answered')
@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT], ids=['SIGTERM', 'SIGINT'])
def test_signal_to_bringup_closes_the_bag(tmp_path, sig):
    """Given a flight under way, when quad_bringup gets SIGTERM or SIGINT, then it stops
    every node, exits 128 + N (143, 130), and leaves a complete bag (metadata.yaml, rosbags
    reads it, counts agree, every step up to the stop), no process, no shared memory."""
    run = Run(tmp_path, domain(1 if sig == signal.SIGTERM else 2))
    try:
        seen = run.wait_under_way()
        t_sig = time.monotonic()
        run.p.send_signal(sig)
        rc = run.wait()
        t_stop = time.monotonic() - t_sig
        text = run.text()
        assert rc == graph.EXIT_SIGNAL_BASE + sig, text
        name = signal.Signals(sig).name
        assert (f'quad_bringup: interrupted by {name}: stopped every node, the bag is kept'
                in text)
        assert 'Traceback' not in text
        check_nothing_left(run)
        n = check_complete_bag(run.bag)
        assert n >= seen and n * DT < FLIGHT_S
        assert plant_stopped_at(run) == pytest.approx(n * DT, abs=1e-9)
        report(f'quad_bringup {name}', exit=rc, stop_wall_s=round(t_stop, 2),
               steps_in_bag=n)
    finally:
        run.kill()


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT], ids=['SIGTERM', 'SIGINT'])
def test_signal_to_bringup_before_the_flight_writes_nothing(tmp_path, sig):
    """Given the four nodes started and waiting for their parameters (quad_sim.graph.prestart)
    while quad_bringup still reads its --params-file (a FIFO nobody writes, so it waits
    there), when quad_bringup gets SIGTERM or SIGINT, then it exits 128 + N with one line,
    no node is left and nothing is written in the bag folder."""
    fifo, bags = tmp_path / 'params.fifo', tmp_path / 'bags'
    os.mkfifo(fifo)
    bags.mkdir()
    dom = domain(12 if sig == signal.SIGTERM else 13)
    p = subprocess.Popen([BRINGUP, '--duration', '1', '--bag-dir', str(bags), '--params-file',
                          str(fifo), '--domain-id', str(dom)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + START_TIMEOUT
        nodes = []
        while len(nodes) < 4 and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
            nodes = [q for q, cmd in processes_of_run(dom, str(bags)) if q != p.pid]
        assert len(nodes) == 4 and p.poll() is None, p.stderr.read() if p.poll() else nodes
        p.send_signal(sig)
        out, err = p.communicate(timeout=STOP_TIMEOUT)
        name = signal.Signals(sig).name
        assert p.returncode == graph.EXIT_SIGNAL_BASE + sig, err
        assert err.strip().splitlines() == [
            f'quad_bringup: interrupted by {name} before the flight: stopped every node before '
            'any read its parameters, nothing was written'], err
        assert out == ''
        assert [q for q, _ in processes_of_run(dom, str(bags)) if q != p.pid] == []
        assert list(bags.iterdir()) == []
    finally:
        p.kill()
        p.communicate()


@pytest.mark.bag_contract(slack=1, reason='the state the silent controller never answered')
def test_controller_silent_in_lockstep_plant_names_it(tmp_path):
    """Given a lockstep flight under way, when bsmc_controller stops answering but stays
    alive (SIGSTOP), then after --timeout plant_sim says which node is silent and exits 3,
    quad_bringup reports that with the plant's line, stops every node (the stopped one too)
    and exits 1; the bag is closed and holds every step up to the silence."""
    timeout = 1.0  # [s] wall
    run = Run(tmp_path, domain(10), '--timeout', str(timeout))
    try:
        run.wait_under_way()
        pid = run.node_pid('quad_bsmc.nodes.controller')
        t0 = time.monotonic()
        os.kill(pid, signal.SIGSTOP)
        rc = run.wait()
        t_stop = time.monotonic() - t0
        text = run.text()
        assert rc == 1, text
        line = [ln for ln in run.err if ln.startswith('quad_bringup: plant_sim exited')]
        assert len(line) == 1, text
        assert re.fullmatch(r'quad_bringup: plant_sim exited with code 3 \(timed out waiting '
                            r'for a peer\): no rotor_cmd for t = [0-9.]+ s within 1 s: '
                            r'silent node: bsmc_controller; stopped every node', line[0]), line[0]
        assert 'Traceback' not in text
        check_nothing_left(run)
        n = check_complete_bag(run.bag, frozen_controller=True)
        t_silent = float(re.search(r'no rotor_cmd for t = ([0-9.]+) s', line[0]).group(1))
        assert n * DT == pytest.approx(t_silent, abs=1e-9)   # every step before the silence
        report('controller silent (lockstep)', exit=rc, stop_wall_s=round(t_stop, 2),
               silent_at_s=t_silent, steps_in_bag=n)
    finally:
        run.kill()   # SIGCONT, then SIGKILL, to every process of the run


def test_divergence_through_the_graph_is_reported_and_marked(tmp_path):
    """Given a scenario that diverges (BSMC with a 40 ms odometry delay), quad_bringup says
    'diverged at t = ...' and exits 4; the bag is closed, rosbags reads it up to that time,
    run_info.yaml and quad_analyze --json mark the run as diverged at the same time."""
    from quad_sim.scenarios import get_scenario
    assert get_scenario('delay40_bsmc').odom_delay > 0
    run = Run(tmp_path, domain(11), '--scenario', 'delay40_bsmc', duration=2.0)
    try:
        rc = run.wait()
        text = run.text()
        assert rc == graph.EXIT_DIVERGED, text
        m = re.search(r'quad_bringup: diverged at t = ([0-9.]+) s', text)
        assert m, text
        t_div = float(m.group(1))
        assert 0.0 < t_div < 2.0
        check_nothing_left(run)
        n = check_complete_bag(run.bag)
        assert n * DT == pytest.approx(t_div, abs=1e-9)   # every step before the divergence
        with open(os.path.join(run.bag, 'run_info.yaml'), encoding='utf-8') as f:
            info = yaml.safe_load(f)
        assert info['diverged'] is True and info['diverged_at'] == pytest.approx(t_div)
        # a diverged plant still says its stale commands (lockstep: none) for run_info.yaml
        assert info['stale_commands'] == 0 and info['failsafe_events'] == []
        res = subprocess.run([sys.executable, '-m', 'quad_bsmc.apps.analyze', run.bag,
                              '--json'], capture_output=True, text=True, timeout=300,
                             env=run.env)
        assert res.returncode == 0, res.stderr
        doc = json.loads(res.stdout)
        assert doc['diverged'] is True and doc['diverged_at'] == pytest.approx(t_div)
        report('divergence', exit=rc, diverged_at_s=t_div, steps_in_bag=n)
    finally:
        run.kill()


# -- 3. and 4. the recorder stopped or killed alone ---------------------------------------

def test_recorder_sigterm_closes_its_bag_and_stops_the_run(tmp_path):
    """Given a flight under way, when bag_recorder alone gets SIGTERM, then its bag is
    closed (rosbags reads it, nothing missing up to the plant's stop), and quad_bringup says
    the run is no longer recorded, stops every node and exits 1."""
    run = Run(tmp_path, domain(3))
    try:
        seen = run.wait_under_way()
        rc, t_stop, text = run.signal_node('quad_sim.nodes.recorder', signal.SIGTERM)
        assert rc == 1, text
        assert ('quad_bringup: bag_recorder stopped on SIGTERM before the end of the run: '
                'the run is no longer recorded; stopped every node') in text
        assert 'Traceback' not in text
        check_nothing_left(run)
        n = check_complete_bag(run.bag)
        t_plant = plant_stopped_at(run)
        assert n >= seen and t_plant < FLIGHT_S
        # the recorder drained until the plant stopped: not one step is missing
        assert n * DT == pytest.approx(t_plant, abs=1e-9)
        report('recorder SIGTERM', exit=rc, stop_wall_s=round(t_stop, 2), steps_in_bag=n,
               plant_stopped_s=t_plant)
    finally:
        run.kill()


@pytest.mark.bag_contract(counts=False, reason='recovered up to its last complete chunk of a '
                          'killed recorder: each topic ends where the recorder had taken it, '
                          'which a dropped sample can put RESEND_S behind the others')
def test_recorder_sigkill_loses_at_most_about_one_second(tmp_path):
    """Given a flight under way, when bag_recorder is SIGKILLed, then quad_bringup says so,
    stops every node, exits 1 and recovers the bag; load_run and rosbags read it, and it ends
    at most about one simulated second (one chunk, plus bringup's reaction) before the time
    the plant was stopped, which is after the kill."""
    run = Run(tmp_path, domain(4))
    try:
        seen = run.wait_under_way()
        rc, t_stop, text = run.signal_node('quad_sim.nodes.recorder', signal.SIGKILL)
        assert rc == 1, text
        assert ('quad_bringup: bag_recorder was killed by SIGKILL: the run is no longer '
                'recorded; stopped every node') in text
        assert 'quad_bringup: the bag was not closed: recovered ' in text
        assert 'Traceback' not in text
        check_nothing_left(run)
        from quad_bsmc.analysis import load_run
        data = load_run(run.bag)
        t_last = data.t[-1]
        t_plant = plant_stopped_at(run)
        lost = t_plant - t_last
        report('recorder SIGKILL', exit=rc, stop_wall_s=round(t_stop, 2),
               last_step_in_bag_s=round(t_last, 3), plant_stopped_s=t_plant,
               lost_s=round(lost, 3))
        # the complete chunks seen before the kill are all there: every /odom message of them,
        # counted by rosbags. (Not load_run's last step: a step also needs the controller's
        # topics, which on a loaded machine reach the recorder hundreds of steps after the
        # odometry, when a reliable writer resends them: 608 steps once, measured; the killed
        # recorder never had those.)
        assert rosbags_counts(run.bag)[0]['/odom'] >= seen
        assert 0.0 < t_last <= t_plant
        # lost: one chunk [s], plus what the plant flew while bringup reacted (t_stop wall
        # seconds) and, on a loaded machine, the samples a full shared-memory port dropped,
        # which reach the recorder only at their writer's next heartbeat (RESEND_S)
        assert 0.0 <= lost <= 1.0 + (t_stop + RESEND_S) * MAX_LOCKSTEP_RATE
        # bringup rewrote it into a complete bag: another reader opens it
        n = check_complete_bag(run.bag, recovered=True)
        assert (n - 1) * DT >= t_last - 1e-9
    finally:
        run.kill()


# -- 5. the real-time failsafe ------------------------------------------------------------

GENTLE = {'kind': 'circle', 'radius': 0.2, 'omega': 0.5, 'z': 0.2, 'yaw': 0.0}  # [m, rad/s,
# m, rad]: a small slow circle near the start, so that the commands a real-time plant holds
# while a loaded machine delays the controller (or while it is stopped) tilt the vehicle little


def config_with_scenario(tmp_path, name, trajectory):
    """Return a copy of config/ whose scenarios.yaml has one more scenario (name)."""
    cfg = tmp_path / 'config'
    shutil.copytree(config_dir(), cfg)
    data = yaml.safe_load((cfg / 'scenarios.yaml').read_text())
    data['trajectories'][name] = dict(trajectory)
    data['scenarios'][name] = {'trajectory': name}
    (cfg / 'scenarios.yaml').write_text(yaml.safe_dump(data, sort_keys=False))
    return str(cfg)


def plant_topics(bag):
    """
    Return (t [s] (N,), rotor_speeds [rad/s] (N, 4), meas (N, 12)) of every plant step in a
    bag, from /rotor_speeds and /odom (load_run keeps only the steps the controller answered).
    """
    from types import SimpleNamespace
    from quad_sim import cdr
    from quad_sim.bag import BagReader
    from quad_sim.frames import odom_to_state
    speeds, odom = {}, {}
    for topic, _, raw in BagReader(bag).messages(['/rotor_speeds', '/odom']):
        if topic == '/rotor_speeds':
            t, w = cdr.joint_velocity(raw)
            speeds[t] = tuple(w)
        else:
            t, o = cdr.odometry(raw)
            m = np.empty(12)
            odom_to_state(o, m)
            odom[t] = m
    keys = sorted(k for k in speeds if k in odom)
    return SimpleNamespace(t=np.array(keys) * 1e-9,
                           rotor_speeds=np.array([speeds[k] for k in keys]),
                           meas=np.array([odom[k] for k in keys]))


def _phase_runs(data, w_hover, w_descent):
    """Return [(phase, first step, steps)] of a real-time run read from its bag: 'hold' where
    every rotor turns at exactly the hover speed, 'descent' at exactly the descent speed,
    'nominal' elsewhere (the controller's commands)."""
    w = data.rotor_speeds
    phase = np.where(np.all(w == w_hover, axis=1), 1,
                     np.where(np.all(w == w_descent, axis=1), 2, 0))
    edges = np.flatnonzero(np.diff(phase)) + 1
    starts = np.concatenate(([0], edges))
    ends = np.concatenate((edges, [len(phase)]))
    names = {0: 'nominal', 1: 'hold', 2: 'descent'}
    return [(names[int(phase[a])], int(a), int(b - a)) for a, b in zip(starts, ends)]


LATENESS = re.compile(r'max lateness ([0-9.]+) s')
FAILSAFE_OVER = re.compile(r'\[plant_sim\]: failsafe over at t = ([0-9.]+) s')


def _fifo_permitted():
    """Return True if this machine lets us put a process under SCHED_FIFO (a probe child)."""
    p = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])
    try:
        return realtime.raise_priority(p.pid, realtime.fifo_priority()) is None
    finally:
        p.kill()
        p.wait()


@pytest.mark.bag_contract(skip='checked in the test, with the slack the run measured')
def test_realtime_failsafe_is_in_the_bag(tmp_path):
    """Given a real-time flight under way, when bsmc_controller stops answering (SIGSTOP,
    alive) for failsafe_grace + 1 s, then the bag's rotor_speeds show the failsafe as
    quad_sim.failsafe decides it (its timing is proved exactly in test_failsafe.py; this test
    proves the wiring): nominal flight, then hover speed on every rotor for failsafe_grace -
    failsafe_stale, then the descent speed until commands come back, then nominal again (after
    a hold of the steps the plant decided late, if any); the plant logs each change at the step the bag shows. Every duration is read from the bag's
    stamps, with the tolerance the plant measured (its largest lateness of a step decision)."""
    from quad_bsmc.analysis import load_run
    from quad_sim.model import VehicleParams
    from quad_sim.nodes.plant_spec import RUN_DEFAULTS
    from bag_checks import check_bag
    grace = RUN_DEFAULTS['failsafe_grace']  # [s]
    stale = RUN_DEFAULTS['failsafe_stale']  # [s]
    silent = grace + 1.0  # [s] wall the controller stays stopped (the fault itself)
    rf = 0.5  # real-time factor: half speed leaves the loaded 2-core machine room to keep up
    env = dict(os.environ,
               QUAD_BSMC_CONFIG_DIR=config_with_scenario(tmp_path, 'gentle', GENTLE))
    # long enough for any recovery; the test stops it (SIGINT) once commands are back
    run = Run(tmp_path, domain(5), '--realtime', '--realtime-factor', str(rf), '--scenario',
              'gentle', duration=60.0, env=env)
    try:
        run.wait_under_way(topic='/rotor_cmd')  # the controller answers (kernels compiled)
        pid = run.node_pid('quad_bsmc.nodes.controller')
        # the loop's two processes fly under SCHED_FIFO (config/realtime.yaml) where the
        # system permits it: their main thread and their Fast DDS shared-memory listeners,
        # not Fast DDS's other threads nor rclpy's (quad_sim.realtime)
        fifo = _fifo_permitted()
        for module in ('quad_sim.nodes.plant', 'quad_bsmc.nodes.controller'):
            node = run.node_pid(module)
            listeners = set(realtime.receive_threads(node))
            policies = {int(tid): os.sched_getscheduler(int(tid)) & ~os.SCHED_RESET_ON_FORK
                        for tid in os.listdir(f'/proc/{node}/task')}
            loop = {node} | listeners
            assert listeners and len(policies) > len(loop), (module, policies)
            want = {tid: os.SCHED_FIFO if fifo and tid in loop else os.SCHED_OTHER
                    for tid in policies}
            assert policies == want, (module, policies, loop)
        seen = len(run.err)
        t_stop = time.monotonic()
        os.kill(pid, signal.SIGSTOP)
        time.sleep(silent)
        os.kill(pid, signal.SIGCONT)
        measured = time.monotonic() - t_stop  # [s] wall: at least this long without commands
        # the event: the plant says it descended, then that commands are back

        def back():
            lines = run.err[seen:]
            down = [i for i, ln in enumerate(lines) if FAILSAFE.search(ln)]
            return bool(down) and any(FAILSAFE_OVER.search(ln) for ln in lines[down[0]:])
        end = time.monotonic() + START_TIMEOUT
        while run.p.poll() is None and time.monotonic() < end and not back():
            run.note()
            time.sleep(0.1)
        assert back(), run.text()
        run.p.send_signal(signal.SIGINT)
        rc = run.wait()
        text = run.text()
        assert rc == 128 + signal.SIGINT, text
        late = [float(m.group(1)) for ln in run.err for m in [LATENESS.search(ln)] if m]
        assert late, text
        # [s] simulated: a decision is late by at most the plant's measured lateness (wall
        # seconds, rf simulated seconds each), plus a step at each end
        tol = late[-1] * rf + 2 * DT
        data = plant_topics(run.bag)   # every plant step, answered by the controller or not
        v = VehicleParams(**{k.split('.', 1)[1]: val for k, val in
                             load_run(run.bag).vehicle.items()})
        w_h = v.hover_speed()  # [rad/s]
        w_fs = np.sqrt(RUN_DEFAULTS['failsafe_thrust']) * w_h  # [rad/s]
        runs = _phase_runs(data, w_h, w_fs)
        # the silence: the longest descent after the flight began (a loaded machine may also
        # show a start-up descent or a short hold without one: each is its own failsafe)
        flown = next(i for i, r in enumerate(runs) if r[0] == 'nominal')
        i_d = max((i for i in range(flown, len(runs)) if runs[i][0] == 'descent'),
                  key=lambda i: runs[i][2])
        hold_steps = runs[i_d - 1][2] if runs[i_d - 1][0] == 'hold' else 0
        k_h = runs[i_d][1] - hold_steps
        assert runs[i_d - 1 - (hold_steps > 0)][0] == 'nominal', runs[flown:i_d + 2]
        # commands back: nominal, or first a hold of the steps decided later than
        # failsafe_stale after the first command came back (the plant's lateness: a run
        # niced beside a full test run showed descent, 1 step of hold, nominal)
        i_n = i_d + 1
        late_steps = int(np.ceil(tol / DT))
        back_hold = 0
        if i_n < len(runs) and runs[i_n][0] == 'hold' and runs[i_n][2] <= late_steps:
            back_hold = runs[i_n][2]
            i_n += 1
        assert i_n < len(runs) and runs[i_n][0] == 'nominal', (runs[i_d - 2:], late_steps)
        hold_s = hold_steps * DT
        descent_s = runs[i_d][2] * DT
        report('real-time failsafe', exit=rc, hold_s=round(hold_s, 3),
               descent_s=round(descent_s, 3), silence_wall_s=round(measured, 3),
               max_lateness_s=late[-1], tilt_in_descent_rad=round(float(np.abs(
                   data.meas[runs[i_d][1]:runs[i_d][1] + runs[i_d][2], 6:8]).max()), 3))
        # hold: from the first decision with the last command older than stale to the first
        # older than grace, of wall time (rf simulated seconds per wall second)
        assert abs(hold_s - (grace - stale) * rf) <= tol, (hold_s, (grace - stale) * rf, tol)
        # descent: from grace after the last command until one comes back after SIGCONT
        assert descent_s >= (measured - grace) * rf - tol, (descent_s, measured, tol)
        # the plant logged each change at the step the bag shows it
        t_d, t_over = data.t[runs[i_d][1]], data.t[runs[i_n][1]]
        logged = {(m.group(1), m.group(2)) for ln in run.err for m in [re.search(
            r'\[plant_sim\]: failsafe (at|over at) t = ([0-9.]+) s', ln)] if m}
        assert ('at', f'{t_d:.3f}') in logged, (t_d, logged)
        assert ('over at', f'{t_over:.3f}') in logged, (t_over, logged)
        if hold_steps:
            assert ('at', f'{data.t[k_h]:.3f}') in logged, (data.t[k_h], logged)
        assert f'descending at {RUN_DEFAULTS["failsafe_thrust"]:g} m g' in text
        # every logged change is in run_info.yaml, in quad_analyze --json and said in
        # quad_bringup's last line, with the stale commands the plant counted
        from quad_bsmc.apps.analyze import analyse
        with open(os.path.join(run.bag, 'run_info.yaml'), encoding='utf-8') as f:
            info = yaml.safe_load(f)
        prio = realtime.fifo_priority()
        if fifo:
            assert info['scheduling'] == {'plant_sim': f'SCHED_FIFO {prio}',
                                          'bsmc_controller': f'SCHED_FIFO {prio}'}, info
        else:
            assert set(info['scheduling']) == {'plant_sim', 'bsmc_controller'}, info
            assert all(v.startswith('normal: ') for v in info['scheduling'].values()), info
            assert 'real-time scheduling (SCHED_FIFO) refused for plant_sim' in text
        evs = info['failsafe_events']
        assert {'t': round(float(t_d), 3), 'phase': 'descent'} in evs, evs
        assert {'t': round(float(t_over), 3), 'phase': 'nominal'} in evs, evs
        assert len(evs) == len([ln for ln in run.err if re.search(
            r'\[plant_sim\]: failsafe (at|over at) t = ', ln)]), (evs, text)
        n_stale = [int(m.group(1)) for ln in run.err
                 for m in [re.search(r'\[plant_sim\]: stopped at .* stale commands (\d+)', ln)]
                 if m]
        assert n_stale and info['stale_commands'] == n_stale[-1], text
        assert run.out[-1].startswith('FAILSAFE took over') and 'descent at t = ' in run.out[-1]
        assert run.out[-1].endswith(f'stale commands {n_stale[-1]}'), run.out[-1]
        assert analyse(run.bag, progress=False)[1]['failsafe_events'] == evs
        # the bag contract: the plant's topics hold every step but the one the SIGINT came
        # in; the controller answers at most every state, and a stall costs it those it
        # dropped from its queue (at most the silence and the time it took to catch up:
        # the descent and the stale answers after it)
        check_bag(run.bag, slack=1, controller_slack=runs[i_d][2] + hold_steps + back_hold
                  + int(np.ceil((stale * rf + tol) / DT)))
        check_nothing_left(run)
    finally:
        run.kill()   # SIGCONT, then SIGKILL, to every process of the run


# -- 6. the bag folder: unwritable, too small, a write failing mid-run --------------------

def test_unwritable_bag_folder_exits_2_before_starting(tmp_path):
    """Given a bag folder that cannot be created (under a regular file) or written (/proc;
    we run as root, so permission bits would not stop us), quad_bringup prints one line
    naming the folder and exits 2 without starting a node."""
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a folder')
    cases = ((str(blocker / 'sub'), 'cannot create the bag folder: Not a directory'),
             ('/proc', 'the bag folder is not writable'))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain(6)), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    for folder, why in cases:
        res = subprocess.run([BRINGUP, '--duration', '1', '--bag-dir', folder, '--bag-name',
                              'run', '--domain-id', str(domain(6))], env=env,
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 2, res.stderr
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f'quad_bringup: {folder}: {why}'), \
            lines
        assert res.stdout == ''
        assert processes_of_run(domain(6), 'quad_') == []
    assert sorted(os.listdir(tmp_path)) == ['a_file']


def test_recorder_alone_refuses_an_unusable_bag_path(tmp_path):
    """bag_recorder started by hand with a bag_path it cannot create says so in one line
    and exits 2."""
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a folder')
    recorder = os.path.join(os.path.dirname(sys.executable), 'bag_recorder')
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain(6)), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    res = subprocess.run([recorder, '--ros-args', '-p', f'bag_path:={blocker}/sub/bag'],
                         env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        f'bag_recorder: cannot create bag directory {blocker}/sub/bag: Not a directory'), lines
    assert 'recording to' not in res.stdout


class _Fs:
    """A fake os.statvfs result."""

    def __init__(self, free_bytes, frsize=4096):
        self.f_frsize = frsize
        self.f_bavail = free_bytes // frsize


def test_free_space_check_counts_the_expected_bag(tmp_path):
    """check_bag_folder refuses a file system with less free space than bytes per simulated
    second x duration x margin + the minimum of config/recording.yaml, in one line naming
    the folder, the figures and the file; it accepts one with enough."""
    fig = recording.recording_figures()
    assert fig['bag.bytes_per_sim_second'] > 0
    need = recording.bag_bytes_needed(50.0)
    assert need == pytest.approx(fig['bag.bytes_per_sim_second'] * 50.0
                                 * fig['bag.size_margin'] + fig['bag.min_free'])
    recording.check_bag_folder(str(tmp_path), 50.0, statvfs=lambda p: _Fs(int(need) + 8192))
    with pytest.raises(UsageError) as err:
        recording.check_bag_folder(str(tmp_path), 50.0, statvfs=lambda p: _Fs(int(need) - 8192))
    msg = str(err.value)
    assert msg.startswith(f'{tmp_path}: not enough free space for the bag: ')
    assert 'recording.yaml' in msg and '50 s' in msg and '\n' not in msg
    assert os.listdir(tmp_path) == []  # the probe file is gone


def test_too_little_free_space_exits_2_before_starting(tmp_path):
    """Given a bag size figure that no disk can hold (a copy of config/ with
    bytes_per_sim_second raised), quad_bringup says there is not enough free space and exits
    2 before starting any node."""
    cfg = tmp_path / 'config'
    shutil.copytree(config_dir(), cfg)
    text = (cfg / 'recording.yaml').read_text()
    new = re.sub(r'bytes_per_sim_second: [0-9.e+]+', 'bytes_per_sim_second: 1.0e15', text)
    assert new != text
    (cfg / 'recording.yaml').write_text(new)
    bags = tmp_path / 'bags'
    env = dict(os.environ, QUAD_BSMC_CONFIG_DIR=str(cfg), ROS_DOMAIN_ID=str(domain(7)),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    res = subprocess.run([BRINGUP, '--duration', '1', '--bag-dir', str(bags), '--domain-id',
                          str(domain(7))], env=env, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        f'quad_bringup: {bags}: not enough free space for the bag: '), lines
    assert os.listdir(bags) == []
    assert processes_of_run(domain(7), 'quad_') == []


@pytest.mark.bag_contract(counts=False, reason='recovered up to its last complete chunk of a '
                          'recorder stopped by a failed write (see the SIGKILL test)')
def test_disk_write_failure_mid_run(tmp_path):
    """Given a file-size limit (RLIMIT_FSIZE, SIGXFSZ ignored: write() fails with EFBIG as on
    a full disk) on the run, when the bag outgrows it, then bag_recorder says the disk write
    failed and what the bag holds, exits 1, quad_bringup stops every node and exits 1, and
    the bag is recovered up to the failure (load_run and rosbags read it)."""
    limit = 1_500_000  # [B]: above a Fast DDS segment (0.55 MB), about 2.5 s of bag

    def limit_file_size():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    run = Run(tmp_path, domain(8), preexec_fn=limit_file_size)
    try:
        end = time.monotonic() + START_TIMEOUT
        while run.p.poll() is None and time.monotonic() < end:
            run.note()
            time.sleep(0.2)
        rc = run.wait()
        text = run.text()
        assert rc == 1, text
        failed = [ln for ln in run.err if ln.startswith('[bag_recorder] bag_recorder: disk '
                                                        'write failed: ')]
        assert len(failed) == 1, text
        assert 'File too large' in failed[0]
        upto = float(re.search(r'holds the messages up to t = ([0-9.]+) s', failed[0]).group(1))
        assert ('quad_bringup: bag_recorder exited with code 1 (error): disk write failed: '
                in text and 'the run is no longer recorded; stopped every node' in text)
        assert 'quad_bringup: the bag was not closed: recovered ' in text
        assert 'Traceback' not in text
        check_nothing_left(run)
        mcap = os.path.join(run.bag, 'run_0.mcap')
        assert os.path.getsize(mcap) <= limit
        from quad_bsmc.analysis import load_run
        data = load_run(run.bag)
        t_plant = plant_stopped_at(run)
        report('disk write failure', exit=rc, recorder_says_upto_s=upto,
               last_step_in_bag_s=round(data.t[-1], 3), plant_stopped_s=t_plant)
        # the bag holds what the recorder said (reference chunks are stamped up to 0.1 s
        # ahead of the step they start at)
        assert upto - 0.15 - RESEND_S * MAX_LOCKSTEP_RATE <= data.t[-1] <= upto
        assert t_plant < FLIGHT_S
        n = check_complete_bag(run.bag, recovered=True)
        assert (n - 1) * DT >= data.t[-1] - 1e-9
    finally:
        run.kill()


# -- 7. a clean stop ----------------------------------------------------------------------

def test_clean_stop_leaves_no_process_and_no_shared_memory(tmp_path):
    """Given a normal short run, quad_bringup exits 0, and no process of the run and no
    shared-memory file it created is left; the bag holds every step."""
    duration = 3.0
    run = Run(tmp_path, domain(9), duration=duration)
    try:
        end = time.monotonic() + START_TIMEOUT
        while run.p.poll() is None and time.monotonic() < end:
            run.note()
            time.sleep(0.2)
        rc = run.wait()
        assert rc == 0, run.text()
        check_nothing_left(run)
        assert check_complete_bag(run.bag) == int(round(duration / DT))
        report('clean stop', exit=rc, shm_files_used=len(run.shm_used))
    finally:
        run.kill()


# -- 8. a plant whose process does not end after its flight ---------------------------------

FAKE_NODE = '''
import signal, sys, time
name = sys.argv[1]
print(f'{name}: ready', flush=True)
if name == 'plant_sim':
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # hung in its teardown: deaf to the stop
    print('[INFO] [0.0] [plant_sim]: step 0 now: the graph is matched', flush=True)
    print('[INFO] [0.0] [plant_sim]: done: 10 steps (0.010 s simulated) in 0.01 s wall, '
          'real-time factor 1.00; refused commands 0, stale commands 0', flush=True)
else:
    signal.signal(signal.SIGINT, lambda *_: sys.exit(0))
time.sleep(600)
'''


def test_a_plant_that_does_not_end_after_its_done_line_is_killed(tmp_path, monkeypatch):
    """Given a plant_sim that said its flight is done and then never ends (a CI run saw its
    ROS teardown spin for 15 min), run_graph kills it graph.EXIT_AFTER_DONE after the done
    line, stops the others, and returns 0 (the flight and the bag are whole) with a message
    naming it and killed_after_done in the run info; no process is left. The nodes are stand-ins
    (commands=): this is the supervisor alone, without ROS."""
    monkeypatch.setattr(graph, 'EXIT_AFTER_DONE', 1.0)
    commands = {n: [sys.executable, '-c', FAKE_NODE, n] for n in graph.NODES}
    params = {'plant_sim': {'lockstep': True}, 'bsmc_controller': {},
              'trajectory_generator': {}}
    t0 = time.monotonic()
    code, message, info = graph.run_graph(
        {'scenario': 'fake', 'duration': 0.01}, params, str(tmp_path / 'run'), quiet=True,
        commands=commands)
    wall = time.monotonic() - t0
    assert code == 0, message
    assert message.startswith('plant_sim did not end within 1 s of its done line'), message
    assert 'killed' in message and info['killed_after_done'] == ['plant_sim']
    assert info['steps'] == 10
    assert 1.0 <= wall < 1.0 + graph.STOP_TIMEOUT, wall   # not the others' stop timeout
    left = [pid for pid, cmd in children_of(os.getpid()).items()
            if 'hung in its teardown' in cmd]
    assert left == [], left
