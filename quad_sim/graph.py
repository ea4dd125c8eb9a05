"""
The process supervisor of quad_bringup: start the four node processes, watch them, stop them
all, leave a closed (or recovered) bag with run_params.yaml and run_info.yaml beside it.

Everything is checked before anything starts (bad input: one line, exit 2), the bag folder too:
it must be writable and its file system must have room for the expected bag
(config/recording.yaml). If a process dies, exits or stops before the run is over (a killed
controller, a recorder stopped by a signal or by a failed disk write), run_graph names it,
stops the others and returns exit 1; a bag whose recorder did not close it is recovered up to
its last complete chunk. No process is left behind.

Exit codes: 0 done, 1 a node failed (named on stderr), 2 bad input or an unusable bag folder,
4 the vehicle diverged, 128 + N when stopped by signal N (130 SIGINT, 143 SIGTERM; every node
is stopped and the bag is closed).

The command line (quad_bringup) is quad_bsmc.apps.bringup; this module knows no control law:
the controller is one node of the graph, named by its module, or a command of the user's
(commands=, quad_bringup --controller-cmd) started in its place with the same ROS arguments
and supervised, recorded and stopped like the others. Such a command prints no ready line: the
plant is started without waiting for one, and its readiness judge (quad_sim.readiness) waits
for what it matches itself (the command's rotor_cmd publisher and odom subscription).
"""

import math
import os
import shlex
import signal
import subprocess
import sys
import tempfile
import threading
import time

from quad_sim import realtime, recording, yaml_io
from quad_sim.cli import (EXIT_DIVERGED, EXIT_FAIL, EXIT_OK, EXIT_SILENT, EXIT_USAGE,
                          GRAPH_NODES, PARAMS_GATE_ENV, PARAMS_GATE_LINE, ready_line,
                          signal_name, STEP0_LINE, UsageError)
from quad_sim.config import ConfigError, dds_env, nest
from quad_sim.dds_shm import remove_orphan_shm, shm_of
from quad_sim.nodes.launch import PROCESS_ENV

NODES = GRAPH_NODES
MODULES = {
    'plant_sim': 'quad_sim.nodes.plant',
    'bsmc_controller': 'quad_bsmc.nodes.controller',
    'trajectory_generator': 'quad_sim.nodes.trajectory',
    'bag_recorder': 'quad_sim.nodes.recorder',
}
EXIT_MEANING = {EXIT_USAGE: 'bad parameters', EXIT_SILENT: 'timed out waiting for a peer',
                EXIT_DIVERGED: 'the vehicle diverged'}
EXIT_SIGNAL_BASE = 128  # stopped by signal N: exit 128 + N (the shell's convention)
# [s] wall time between checks of the processes while nothing happens; an exit, the
# recorder's stopping line and a signal wake the check at once (Graph.changed)
POLL_PERIOD = 0.05
# [s] wall time between checks of the processes being stopped: a clean stop takes about
# 0.1 s here, and a check is one wait4 per process
STOP_POLL = 0.005
# [s] wall time between looks at the starting nodes' output (a look is a scan of a few lines)
STARTED_POLL = 0.02
RECORDER_START_TIMEOUT = 30.0  # [s] wall time for bag_recorder to open its bag
READY_TIMEOUT = 120.0  # [s] wall time for the controller and the generator to say they are ready
# the processes, started at once in this order (the plant loads its kernels while the others
# start, and waits for them: quad_sim.readiness). Started one after the other (the recorder
# opened its bag, then the controller and the generator said ready, then the plant), step 0
# of `quad_bringup --duration 1` came 7.6-9.4 s after the command, against 4.9-5.7 s at once
# (quad_bench --part startstop, three of each alternately in one session, niced beside a
# test run)
START_ORDER = ('plant_sim', 'bag_recorder', 'bsmc_controller', 'trajectory_generator')
# what each node prints once it is up, and how long the supervisor waits for it [s]
STARTED = {'bag_recorder': ('recording to', RECORDER_START_TIMEOUT),
           'bsmc_controller': (ready_line('bsmc_controller'), READY_TIMEOUT),
           'trajectory_generator': (ready_line('trajectory_generator'), READY_TIMEOUT)}
# [s] wall time a node gets to stop after SIGINT before it is killed: a node waits up to 5 s
# (ros_common.flush_publishers) for acknowledgements, which a killed subscriber never sends
STOP_TIMEOUT = 15.0
RECORDER_STOPPING = 'bag_recorder: stopping'  # what bag_recorder prints when it gets a signal
# [s] wall time plant_sim gets to end its process after its done line (its flight flown and
# every message acknowledged: what is left is its ROS teardown, 0.1-0.15 s here), then it is
# killed: a CI run saw it spin 15 min there, in Fast DDS's DomainParticipant::set_listener
# (gdb), the other nodes stopped, and quad_bringup waited for it until the test killed it
EXIT_AFTER_DONE = STOP_TIMEOUT
SHM_NOTE_PERIOD = 1.0         # [s] wall time between looks at the files each node uses


def write_params(path, node_params, bag_path, shared=None):
    """
    Write one ROS parameter YAML holding every node's parameters (use_sim_time on).

    :param shared: flat parameters for every node (a '/**' section, first, so that a node's
        own section wins), with use_sim_time on; None: no such section
    """
    doc = {}
    if shared is not None:
        body = nest(shared)
        body['use_sim_time'] = True
        doc['/**'] = {'ros__parameters': body}
    for node, flat in node_params.items():
        body = nest(flat)
        body['use_sim_time'] = True
        doc[node] = {'ros__parameters': body}
    doc['bag_recorder'] = {'ros__parameters': {'bag_path': bag_path, 'use_sim_time': True}}
    with open(path, 'w', encoding='utf-8') as f:
        yaml_io.dump(doc, f, sort_keys=False)


def command_label(argv):
    """Return how a user's command is named in the messages: 'controller command NAME'
    (NAME: the last word of it that names a file, else its first word)."""
    files = [a for a in argv if os.path.sep in a or os.path.isfile(a)]
    return f'controller command {os.path.basename(files[-1] if files else argv[0])}'


class Graph:
    """The four processes, started and stopped together."""

    def __init__(self, params_path, env, quiet, commands=None, keep_fds=(), fifo=None,
                 gated=False):
        """
        Prepare (nothing starts yet).

        :param commands: node name -> the argv of a user's command started in its place
        :param keep_fds: file descriptors every node inherits (a ROS domain's lock,
            quad_sim.domains: held as long as a node lives)
        :param fifo: node name -> the SCHED_FIFO priority its process gets (quad_sim.realtime)
        :param gated: the nodes start before params_path is written and wait for open_gate()
            (prestart)
        """
        self.gated = gated
        self.fifo = dict(fifo or {})
        self.scheduling = {}   # label -> 'SCHED_FIFO N', or 'normal: why it was refused'
        self.fifo_refused = {}  # label -> why the system refused SCHED_FIFO
        self.params_path = params_path
        self.keep_fds = tuple(keep_fds)
        self.env = env
        self.quiet = quiet
        self.commands = dict(commands or {})
        self.labels = {n: command_label(self.commands[n]) if n in self.commands else n
                       for n in NODES}
        self.procs = {}
        self.logs = {n: [] for n in NODES}
        self.peak_rss_kib = {}
        self.recorder_stopping = None  # the line bag_recorder printed when it got a signal
        self.landed = False   # plant_sim said it flew every step (its done line; steps_flown)
        self.interrupted = set()   # the nodes sent SIGINT (interrupt)
        self.shm = {n: set() for n in NODES}  # Fast DDS files each node uses (shm_of)
        self._shm_noted = -math.inf
        self._echo = threading.Lock()
        self.changed = threading.Event()   # a node exited or the recorder is stopping

    def start(self, name):
        """Start one node process."""
        cmd = (list(self.commands[name]) if name in self.commands
               else [sys.executable, '-m', MODULES[name]])
        cmd += ['--ros-args', '--params-file', self.params_path]
        env = self.env
        if name not in self.commands and PROCESS_ENV.get(name):
            env = {**PROCESS_ENV[name], **env}
        if self.gated:
            env = dict(env, **{PARAMS_GATE_ENV: '1'})
        p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, start_new_session=True, text=True,
                             bufsize=1, pass_fds=self.keep_fds,
                             stdin=subprocess.PIPE if self.gated else None)
        self.procs[name] = p
        if name in self.fifo:
            # Popen returns once the child exec'd: it is importing, its threads are not made
            # (its Fast DDS listeners get the priority at the plant's step 0: _pump)
            why = realtime.raise_priority(p.pid, self.fifo[name])
            label = self.labels[name]
            if why is None:
                self.scheduling[label] = f'SCHED_FIFO {self.fifo[name]}'
            else:
                self.scheduling[label] = f'normal: {why}'
                self.fifo_refused[label] = why
        th = threading.Thread(target=self._pump, args=(name, p), daemon=True)
        th.start()
        return p

    def _pump(self, name, p):
        step0 = name == 'plant_sim' and bool(self.fifo)
        for line in p.stdout:
            line = line.rstrip('\n')
            self.logs[name].append(line)
            if step0 and STEP0_LINE in line:
                # every participant is matched: the loop nodes' listener threads all exist (at
                # a node's ready line one of its two was, once, not yet made)
                step0 = False
                for n in self.fifo:
                    self._raise_receive_threads(n)
            if name == 'bag_recorder' and line.startswith(RECORDER_STOPPING):
                self.recorder_stopping = line
            if name == 'plant_sim' and not self.landed and steps_flown([line]) is not None:
                self.landed = True
                self.changed.set()
            if not self.quiet:
                with self._echo:  # one write per line: the nodes' lines never interleave
                    sys.stderr.write(f'[{self.labels[name]}] {line}\n')
                    sys.stderr.flush()
            if self.recorder_stopping is not None:
                self.changed.set()
        self.changed.set()   # its output ended: it exited (or closed it)

    def _raise_receive_threads(self, name):
        """Give the Fast DDS listeners of a loop node under SCHED_FIFO the priority too
        (quad_sim.realtime), or note why not in its scheduling."""
        label = self.labels[name]
        if label in self.fifo_refused or name not in self.procs:
            return
        why = realtime.raise_receive_threads(self.procs[name].pid, self.fifo[name])
        if why is not None:
            self.scheduling[label] += f', its DDS listeners normal: {why}'

    def poll(self, name):
        """Return the exit code of a node (None while it runs), keeping its peak memory."""
        p = self.procs[name]
        if p.returncode is None:
            pid, status, ru = os.wait4(p.pid, os.WNOHANG)
            if pid == p.pid:
                p.returncode = os.waitstatus_to_exitcode(status)
                self.peak_rss_kib[name] = ru.ru_maxrss
        return p.returncode

    def open_gate(self):
        """Tell the gated nodes that the params file is written (ros_common.wait_for_params).
        A node that died meanwhile is noticed by the supervisor's checks."""
        for p in self.procs.values():
            if p.stdin is not None:
                try:
                    p.stdin.write(PARAMS_GATE_LINE + '\n')
                    p.stdin.close()
                except OSError:   # it ended: its exit is reported as any other
                    pass
        self.gated = False

    def abort(self):
        """
        End gated nodes whose gate was never opened: they only imported modules (no ROS
        entity, no file of theirs exists yet), so they are killed and reaped at once, and the
        params file, if it was written, is removed (no node read it).
        """
        for name, p in self.procs.items():
            if p.stdin is not None:
                try:
                    p.stdin.close()
                except OSError:
                    pass
            if self.poll(name) is None:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                while self.poll(name) is None:
                    time.sleep(0.01)
        try:
            os.remove(self.params_path)
        except OSError:   # not written (no file, the folder unusable: the caller says so)
            pass
        self.gated = False

    def wait_started(self, abort):
        """
        Wait until every node of STARTED printed its line, each within its timeout from now;
        return None, or (exit code, message) of the first that died or timed out. Stops
        waiting (None) when abort() became true or plant_sim exited (the caller reports it).
        """
        t0 = time.monotonic()
        # a user's command prints no ready line: the plant's readiness judge waits for it
        waiting = {n: v for n, v in STARTED.items() if n not in self.commands}
        while waiting:
            if abort() or self.poll('plant_sim') is not None:
                return None
            for name, (text, timeout) in list(waiting.items()):
                if any(text in ln for ln in self.logs[name]):
                    del waiting[name]
                    continue
                rc = self.poll(name)
                if rc is None and time.monotonic() - t0 < timeout:
                    continue
                what = ('no bag' if name == 'bag_recorder' else 'not ready')
                why = self.last_lines(name) or (
                    f'{what} after {timeout:g} s' if rc is None else f'exit {rc}')
                return (EXIT_USAGE if rc == EXIT_USAGE else EXIT_FAIL,
                        f'{self.labels[name]} failed: {why}')
            self.changed.wait(STARTED_POLL)
            self.changed.clear()
        return None

    def flying(self):
        """Return whether plant_sim began its first step."""
        return any(STEP0_LINE in ln for ln in self.logs['plant_sim'])

    def note_shm(self, force=False):
        """Every SHM_NOTE_PERIOD (or now, if force), add the shared-memory files each running
        node uses."""
        now = time.monotonic()
        if not force and now - self._shm_noted < SHM_NOTE_PERIOD:
            return
        self._shm_noted = now
        for n, p in self.procs.items():
            if p.returncode is None:
                self.shm[n] |= shm_of(p.pid)

    def remove_shm_of_run(self):
        """
        Remove the shared-memory files the run's nodes used that no live process uses any
        more (after stop_all); return their names.

        A node killed by a signal removes none of its files, and the ports of the others it
        had open are not removed by their owners either. A node that stopped cleanly removes
        its own, but not always: after a controller was SIGKILLed, the final CI run at 49f1ff3
        found 3 files of the run left (fastrtps_port12167 with its semaphore, and
        fastrtps_port7003) with every node stopped and no process using them. So every file of
        the run is a candidate, not only the killed nodes'.
        """
        names = set()
        for n in self.procs:
            names |= self.shm[n]
        return remove_orphan_shm(names)

    def ended_early(self):
        """
        Return (name, exit code or None) of a node other than plant_sim that exited (with any
        code: they all run until stopped) or, for bag_recorder, announced it is stopping;
        None while they all run. A node asked to stop (interrupt) did not end early.
        """
        for n in self.procs:
            if n == 'plant_sim' or n in self.interrupted:
                continue
            rc = self.poll(n)
            if rc is not None:
                return n, rc
        if self.recorder_stopping is not None:
            return 'bag_recorder', None
        return None

    def describe_exit(self, name, rc):
        """Return what happened to a node, for the one line quad_bringup prints."""
        label = self.labels[name]
        if name in self.commands:
            tail = self.last_lines(name, 1)
            if rc is not None and rc < 0:
                return f'{label} was killed by {signal_name(-rc)}'
            return (f'{label} exited (code {rc}) before the end of the run (it must run until '
                    'SIGINT)' + (f': {tail}' if tail else ''))
        if rc is None:  # bag_recorder printed 'bag_recorder: stopping on SIGTERM: ...'
            how = self.recorder_stopping[len(RECORDER_STOPPING):].split(':', 1)[0].strip()
            return ' '.join(w for w in (name, 'stopped', how, 'before the end of the run') if w)
        if rc < 0:
            return f'{name} was killed by {signal_name(-rc)}'
        if rc == 0:
            return f'{name} exited (code 0) before the end of the run'
        tail = self.last_lines(name, 1)
        if tail.startswith(f'{name}: '):
            tail = tail[len(name) + 2:]
        return (f'{name} exited with code {rc} ({EXIT_MEANING.get(rc, "error")})'
                + (f': {tail}' if tail else ''))

    def stop(self, names, timeout=STOP_TIMEOUT):
        """
        SIGINT the named processes (and SIGCONT, so that one stopped by SIGSTOP handles it
        now instead of waiting for the SIGKILL), wait, SIGKILL what is still there.
        """
        names = [n for n in names if n in self.procs]
        self.interrupt(names)
        end = time.monotonic() + timeout
        for n in names:
            while self.poll(n) is None and time.monotonic() < end:
                time.sleep(STOP_POLL)
            if self.poll(n) is None:
                try:
                    os.killpg(self.procs[n].pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                while self.poll(n) is None:
                    time.sleep(0.01)

    def interrupt(self, names):
        """SIGINT (and SIGCONT) the named processes that run and were not sent it yet."""
        for n in names:
            if n in self.procs and n not in self.interrupted and self.poll(n) is None:
                self.interrupted.add(n)
                try:
                    os.killpg(self.procs[n].pid, signal.SIGINT)
                    os.killpg(self.procs[n].pid, signal.SIGCONT)
                except ProcessLookupError:   # it exited meanwhile
                    pass

    def stop_all(self):
        """
        Stop every process: the producers first, the recorder once they are gone (they left
        after their messages were acknowledged, so its drain ends at once). Stopped together,
        the recorder of a run whose controller was killed (its publishers linger, so the
        recorder drains until a quiet spell) closed the bag before the plant, still noticing
        its stop, had published its last applied rotor speeds (test_faults_process).
        """
        self.stop([n for n in ('plant_sim', 'bsmc_controller', 'trajectory_generator')])
        self.stop(['bag_recorder'])

    def last_lines(self, name, n=3):
        """Return the last lines a node printed."""
        return ' | '.join(self.logs[name][-n:])


def node_env(domain_id=None, localhost=False):
    """
    Return the environment of the node processes.

    :param localhost: discovery on this machine whatever this process's environment says
        (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, no ROS_STATIC_PEERS); else LOCALHOST
        unless it is set
    """
    env = dict(os.environ)
    if localhost:
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        env.pop('ROS_STATIC_PEERS', None)
    dds_env(env)   # a user's --controller-cmd gets the Fast DDS profile too
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    if 'HOME' not in env and 'ROS_LOG_DIR' not in env:
        env['ROS_LOG_DIR'] = os.path.join(tempfile.gettempdir(), 'quad_bsmc_ros_log')
    prefix = sys.prefix
    amt = env.get('AMENT_PREFIX_PATH', '')
    if prefix not in amt.split(os.pathsep):
        env['AMENT_PREFIX_PATH'] = prefix + (os.pathsep + amt if amt else '')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def check_command(text, option='--controller-cmd'):
    """
    Return the argv of a user's command line (shell words, shlex), checked before anything
    starts: not empty, its program found (on PATH, or a file that can be executed).

    :raises UsageError: one line naming the option and the problem
    """
    import shutil
    try:
        argv = shlex.split(text)
    except ValueError as exc:
        raise UsageError(f'{option}: {exc}: {text!r}') from None
    if not argv:
        raise UsageError(f'{option}: empty command')
    if shutil.which(argv[0]) is None:
        raise UsageError(f'{option}: {argv[0]!r}: no such program (not on PATH, or not an '
                         'executable file)')
    return argv


def loop_fifo(lockstep, commands=None):
    """Return node -> the SCHED_FIFO priority of the loop's package nodes in a real-time run
    ({} in lockstep, or where config/realtime.yaml gives none; a user's command keeps the
    normal scheduler). :raises ConfigError: a bad config/realtime.yaml"""
    prio = None if lockstep else realtime.fifo_priority()
    return {n: prio for n in realtime.LOOP_NODES if n not in (commands or {})} if prio else {}


def prestart(bag_dir, lockstep, domain_id=None, quiet=False, localhost=False):
    """
    Start the package's four nodes before their parameters exist, for run_graph(graph=...):
    each imports its modules, then waits at its gate (ros_common.wait_for_params) until
    run_graph has written the params file. Return the Graph; abort() it if run_graph is not
    called.

    quad_bringup starts the nodes this way while it imports the laws and builds their
    parameters: its 0.5 s of CPU before the first node started (numba's import, mostly;
    measured 2026-12-25) kept the second core idle. The caller checks its input before (a bad one
    starts nothing) where it can without those modules, after (abort()) where it cannot.

    :param bag_dir: the folder of the bag (the params file is written there, as run_graph's)
    :param lockstep: the run's mode (real time: the loop's nodes get SCHED_FIFO at start)
    """
    params_path = os.path.join(os.path.abspath(bag_dir),
                               f'.quad_bringup_{os.getpid()}.params.yaml')
    graph = Graph(params_path, node_env(domain_id, localhost), quiet, fifo=loop_fifo(lockstep),
                  gated=True)
    try:
        for n in START_ORDER:
            graph.start(n)
    except BaseException:
        graph.abort()
        raise
    return graph


def run_graph(run, node_params, bag_path, domain_id=None, quiet=False, commands=None,
              shared=None, flying=None, keep_fds=(), localhost=False, graph=None):
    """
    Run the graph; return (exit code, message, run info).

    The bag directory holds run_params.yaml (every node's parameters) and run_info.yaml.
    Nothing starts if the bag folder is unusable (exit 2).

    :param run: what run_info.yaml records of the run: scenario, law, mass [kg], wind_scale,
        duration [s] (simulated)
    :param node_params: node name -> its flat parameters
    :param domain_id: ROS_DOMAIN_ID of the nodes (None: the environment's)
    :param quiet: do not echo the nodes' output
    :param commands: node name -> argv of a user's command to start in its place (check_command)
    :param shared: parameters for every node (write_params), e.g. those a user's command needs
    :param flying: a callable run in a thread of its own once step 0 has begun, to do work
        the caller needs after the run while the supervisor only waits (quad_bringup loads
        its metric kernels there, which cost it 1 s after the run)
    :param keep_fds: file descriptors the nodes inherit (Graph)
    :param localhost: keep discovery on this machine whatever the environment says (node_env)
    :param graph: the nodes prestart() started (their parameters written to its params file,
        then their gate opened), or None to start them here; with it, domain_id, quiet,
        localhost and the real-time priorities are prestart()'s and commands and keep_fds
        must be empty

    Called from a thread other than the main one (a Dask worker's), it installs no signal
    handler (Python allows none there): the caller's process handles its signals.
    """
    info = dict(run, diverged=False)
    parent = os.path.dirname(os.path.abspath(bag_path))
    early = graph is not None
    if early and (commands or keep_fds):
        graph.abort()
        raise ValueError('run_graph: a prestarted graph runs the package\'s nodes only')
    params_path = (graph.params_path if early else
                   os.path.join(parent, f'.{os.path.basename(bag_path)}.params.yaml'))
    try:
        recording.check_bag_folder(parent, run['duration'])
        node_params = dict(node_params, plant_sim=dict(
            {'match_timeout': READY_TIMEOUT}, **node_params['plant_sim']))
        write_params(params_path, node_params, bag_path, shared)
        if not early:
            fifo = loop_fifo(node_params['plant_sim'].get('lockstep', True), commands)
    except (UsageError, ConfigError) as exc:
        if early:
            graph.abort()
        return EXIT_USAGE, str(exc), info
    except OSError as exc:
        if early:
            graph.abort()
        return EXIT_USAGE, f'{params_path}: cannot write: {exc.strerror or exc}', info
    if not early:
        graph = Graph(params_path, node_env(domain_id, localhost), quiet, commands, keep_fds,
                      fifo)
    stopping = {'sig': None}

    def on_signal(signum, frame):
        stopping['sig'] = signum
        graph.changed.set()
    old = ({s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
           if threading.current_thread() is threading.main_thread() else {})
    code, message = EXIT_OK, ''
    try:
        # every node starts at once and the plant starts step 0 when the graph is matched
        # (quad_sim.readiness); the supervisor watches each node's start-up itself, so the
        # plant's own wait is as long as the supervisor's (a controller loading or compiling
        # its kernels on a busy machine is late, not silent)
        if early:
            graph.open_gate()
        else:
            for n in START_ORDER:
                if stopping['sig'] is None:
                    try:
                        graph.start(n)
                    except OSError as exc:   # a user's command that cannot be run
                        return EXIT_USAGE, f'{graph.labels[n]}: cannot start: {exc}', info
        if graph.fifo_refused:
            why = next(iter(graph.fifo_refused.values()))
            print(f'quad_bringup: real-time scheduling (SCHED_FIFO) refused for '
                  f'{", ".join(graph.fifo_refused)} ({why}): the loop runs at normal '
                  'priority, and what starts beside it can hold it (config/realtime.yaml; '
                  'README, Benchmarks)', file=sys.stderr, flush=True)
        failed = graph.wait_started(lambda: stopping['sig'] is not None)
        if failed is not None:
            return failed + (info,)
        landed_at = None   # [s] monotonic: when plant_sim's done line was seen
        while True:
            if flying is not None and graph.flying():
                threading.Thread(target=flying, daemon=True).start()
                flying = None
            if stopping['sig'] is not None:
                code = EXIT_SIGNAL_BASE + stopping['sig']
                message = (f'interrupted by {signal_name(stopping["sig"])}: stopped every '
                           'node, the bag is kept')
                break
            if graph.landed:
                # the plant flew every step and its publishers were acknowledged (its done
                # line comes after its flush): the controller and the generator have nothing
                # left to do and stop while the plant's process ends, not after (measured: the
                # plant's teardown and the supervisor's poll were 0.1-0.15 s of the 0.45-0.6 s
                # from the last step to the bag closed)
                graph.interrupt(['bsmc_controller', 'trajectory_generator'])
                if landed_at is None:
                    landed_at = time.monotonic()
                elif (time.monotonic() - landed_at > EXIT_AFTER_DONE
                      and graph.poll('plant_sim') is None):
                    graph.stop(['plant_sim'], timeout=0.0)
                    info['killed_after_done'] = ['plant_sim']
                    message = (f'plant_sim did not end within {EXIT_AFTER_DONE:g} s of its '
                               'done line (its ROS teardown hung): killed; the flight and the '
                               'bag are whole')
                    break
            rc = graph.poll('plant_sim')
            if rc is not None:
                if rc == EXIT_DIVERGED:
                    info['diverged'] = True
                    line = [ln for ln in graph.logs['plant_sim'] if 'diverged at' in ln]
                    message = line[-1].split('plant_sim: ')[-1] if line else 'diverged'
                    try:
                        info['diverged_at'] = float(message.split('t = ')[1].split(' ')[0])
                    except (IndexError, ValueError):
                        pass
                    code = EXIT_DIVERGED
                elif rc != 0:
                    code = EXIT_FAIL
                    message = f'{graph.describe_exit("plant_sim", rc)}; stopped every node'
                break
            early = graph.ended_early()
            if early is not None:
                name, rc = early
                code = EXIT_FAIL
                what = graph.describe_exit(name, rc)
                if name == 'bag_recorder':
                    message = (f'{what}: the run is no longer recorded; stopped every node')
                else:
                    message = f'{what}; stopped every node'
                break
            graph.note_shm()
            graph.changed.wait(POLL_PERIOD)
            graph.changed.clear()
    finally:
        graph.note_shm(force=True)
        graph.stop_all()
        removed = graph.remove_shm_of_run()
        if removed:
            info['shm_files_removed'] = removed
        info['peak_rss_mib'] = {graph.labels[n]: round(v / 1024.0, 1)
                                for n, v in graph.peak_rss_kib.items()}
        steps = steps_flown(graph.logs['plant_sim'])
        if steps is not None:
            info['steps'] = steps
        # here, not at the top: quad_sim.failsafe imports numpy, 0.14 s before quad_bringup
        # could start the nodes (python -X importtime, 2026-12-25)
        from quad_sim.failsafe import failsafe_of
        info.update(failsafe_of(graph.logs['plant_sim']))
        if graph.scheduling:   # here, for every return: the DDS listeners' is set at step 0
            info['scheduling'] = dict(graph.scheduling)
        for s, h in old.items():
            signal.signal(s, h)
        if os.path.isdir(bag_path):
            rec = graph.procs.get('bag_recorder')
            rec_rc = rec.returncode if rec is not None else None
            if rec_rc not in (None, 0):
                from quad_sim.bag import recover_note
                info['recovered'] = recover_note(bag_path)
            os.replace(params_path, os.path.join(bag_path, 'run_params.yaml'))
            with open(os.path.join(bag_path, 'run_info.yaml'), 'w', encoding='utf-8') as f:
                yaml_io.dump(info, f, sort_keys=False)
        elif os.path.exists(params_path):
            os.remove(params_path)
    if info.get('recovered'):
        message = f'{message}\nquad_bringup: {info["recovered"]}' if message else \
            info['recovered']
    return code, message, info


def steps_flown(plant_lines):
    """Return the steps plant_sim reports it flew ('done: N steps ...'), or None if it did not
    say (stopped, diverged or killed: the bag's /clock count is then what was flown)."""
    for line in reversed(plant_lines):
        _, sep, rest = line.partition('done: ')
        if sep and rest.split(' ', 1)[0].isdigit():
            return int(rest.split(' ', 1)[0])
    return None
