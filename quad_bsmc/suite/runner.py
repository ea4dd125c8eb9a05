"""
Fly the runs of a suite (config/scenarios.yaml, suite:) and measure them.

Each run flies in-process on the cores (quad_bsmc.closed_loop, ~0.1 s per 50 s run) or through
the four-process ROS graph (quad_sim.graph, one bag per run, read back by
quad_bsmc.analysis.load_run). Both give a quad_bsmc.record.Record and the metrics are
quad_bsmc.metrics.extended() of it for both, so the two modes agree to rounding (checked on
every run in graph mode: the same run is also flown in-process). In-process, the robustness
map's runs (the suite beyond's group 'map') go through quad_sweep's engine on every core, or
on a Dask cluster. With a cluster (engine=, a quad_bsmc.sweep.engine.DaskEngine), the graph
runs fly on its workers (quad_bsmc.suite.remote), their bags come back to bag_root, and each
is read back and measured here as a local one is.
"""

import os
import re
import time
from dataclasses import dataclass, field

from quad_bsmc import metrics
from quad_bsmc.record import Record
from quad_bsmc.suite import beyond
from quad_bsmc.sweep import engine, fly
from quad_bsmc.sweep.grid import Job, noisy
from quad_sim.cli import EXIT_DIVERGED, EXIT_OK
from quad_sim.config import ConfigError

AGREE_REL = 1e-6      # [-] graph vs in-process agreement required on every metric


@dataclass
class RunResult:
    """Outcome of one suite run: metrics, the mode it flew in, and notes."""

    label: str
    group: str
    scenario: object
    params: dict
    mode: str
    metrics: dict
    wall_s: float
    record: Record = None
    notes: list = field(default_factory=list)
    agreement: float = None   # graph mode: max relative difference to the in-process run
    estimate: dict = None     # what the model mass and the position did (suite.beyond)


def by_label(results):
    """Return {label: RunResult}."""
    return {r.label: r for r in results}


def safe_name(label):
    """Return a file-name-safe version of a run label."""
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', label)


def controller_params(item):
    """
    Return the controller parameters of a run: config defaults plus the item's overrides.

    :raises ConfigError: an override that is not a valid controller parameter
    """
    return fly.controller_params(item.params, f'suite item {item.label}')


def has_sensor_model(scn):
    """Return True if the scenario has odometry noise or delay."""
    return scn.odom_delay > 0.0 or noisy(scn)


def select(items, only):
    """Keep the items whose label, scenario name or group is in only (None: all)."""
    if not only:
        return items
    want = set(only)
    kept = [i for i in items if i.label in want or i.scenario.name in want or i.group in want]
    known = {i.label for i in items} | {i.scenario.name for i in items} | {
        i.group for i in items}
    missing = sorted(want - known)
    if missing:
        raise ConfigError(f'--only: {missing[0]!r} is no run, scenario or group of the suite')
    return kept


def run_in_process(item, duration=None):
    """
    Fly one suite item on the cores; return its Record.

    :param duration: override of the scenario's duration [s]
    """
    veh, plant = fly.vehicle_and_plant()
    return fly.fly(item.scenario.with_(duration=duration), controller_params(item), veh, plant)


def graph_job(item, duration=None, timeout=5.0):
    """
    Return what flies a suite item through the graph: {'name': its bag's name, 'run': what
    run_info.yaml records, 'params': node name -> its parameters}.

    :param timeout: lockstep: wall seconds without a command before the run stops
    """
    from quad_bsmc.run_setup import node_params, run_of
    scn = item.scenario.with_(duration=duration)
    params = node_params(scn, item.params, f'suite item {item.label}',
                         command_timeout=timeout)
    return {'name': safe_name(item.label), 'run': run_of(scn, params), 'params': params}


def run_graph(item, bag_root, duration=None, domain_id=None, timeout=5.0):
    """
    Fly one suite item through the four-process graph (quad_sim.graph); return the Record
    read back from its bag, bag_root/<label>.

    :raises RuntimeError: the graph failed (not: the vehicle diverged)
    """
    from quad_bsmc.analysis import load_run
    from quad_sim import graph
    job = graph_job(item, duration, timeout)
    os.makedirs(bag_root, exist_ok=True)
    bag_path = os.path.abspath(os.path.join(bag_root, job['name']))
    code, message, _ = graph.run_graph(job['run'], job['params'], bag_path, domain_id,
                                       quiet=True)
    if code not in (EXIT_OK, EXIT_DIVERGED) or not os.path.isdir(bag_path):
        raise RuntimeError(f'{item.label}: graph run failed (exit {code}): {message}')
    return load_run(bag_path)


def _sweep_map(items, duration, workers, eng=None):
    """Fly the map group's items through the sweep's engine (eng, else a local one on
    workers processes); return {label: (metrics, estimate, wall [s])}."""
    jobs = [Job(it, it.scenario.with_(duration=duration), controller_params(it))
            for it in items if it.group == beyond.MAP_GROUP]
    if not jobs:
        return {}
    out = {}

    def keep(done):
        out.update({jb.cell.label: (m, e, wall) for jb, m, e, wall in done})
    if eng is not None:
        engine.run(jobs, eng, keep)
        return out
    eng = engine.LocalEngine(workers or os.cpu_count() or 1)
    try:
        engine.run(jobs, eng, keep)
    finally:
        eng.close(cancel=True)
    return out


def run_items(items, mode='in-process', duration=None, bag_root=None, domain_id=None,
              progress=None, on_result=None, keep=(), workers=None, eng=None):
    """
    Fly and measure suite items; return their RunResults in the items' order.

    In-process, the runs of the group beyond.MAP_GROUP (the robustness map) are flown first,
    in parallel on `workers` processes by quad_sweep's engine (quad_bsmc.sweep), the others
    one after the other here; both fly and measure with quad_bsmc.sweep.fly.

    :param mode: 'in-process' or 'graph' (each graph run is also flown in-process, and a
        relative difference above AGREE_REL on any metric is a note of the run)
    :param duration: override of every run's duration [s] (None: the scenarios')
    :param bag_root: graph mode: where the bags go
    :param progress: callable(line) after each run
    :param on_result: callable(RunResult) while the run's record is still attached
    :param keep: labels whose RunResult keeps its record (the others drop it: 50 s runs are
        ~10 MB each)
    :param workers: in-process: the processes that fly the map group (the robustness map,
        quad_bsmc.sweep: its runs have no record, so no on_result)
    :param eng: a Dask cluster (quad_bsmc.sweep.engine.DaskEngine, the caller's to close):
        graph mode: every graph run flies on its workers first (quad_bsmc.suite.remote), then
        each bag is read back and measured here in the items' order; in-process: the map
        group flies on it
    """
    say = progress or (lambda s: None)
    swept = _sweep_map(items, duration, workers, eng) if mode != 'graph' else {}
    remote_walls = {}
    if mode == 'graph' and eng is not None:
        from quad_bsmc.suite import remote
        remote_walls = remote.fly_all({it.label: graph_job(it, duration) for it in items},
                                      eng, bag_root, say)
    results = []
    for i, it in enumerate(items):
        scn = it.scenario.with_(duration=duration)
        notes = []
        if it.label in swept:
            m, est, wall = swept[it.label]
            results.append(RunResult(it.label, it.group, scn, it.params, mode, m, wall,
                                     estimate=est))
            say(f'[{i + 1}/{len(items)}] {it.label}: {mode} (sweep), total IAE '
                f'{m["iae"]["total"]:.4f}, CI {m["chattering_index"]:.3g}, {wall:.1f} s wall')
            continue
        t0 = time.monotonic()
        if it.label in remote_walls:
            from quad_bsmc.analysis import load_run
            rec = load_run(os.path.join(bag_root, safe_name(it.label)))
        elif mode == 'graph':
            rec = run_graph(it, bag_root, duration=duration, domain_id=domain_id)
        else:
            rec = run_in_process(it, duration=duration)
        wall = time.monotonic() - t0 + remote_walls.get(it.label, 0.0)   # the worker's too
        m, est = fly.measure(rec, scn)
        res = RunResult(it.label, it.group, scn, it.params, mode, m, wall, rec, notes,
                        estimate=est)
        if mode == 'graph':
            ref = metrics.extended(run_in_process(it, duration=duration))
            res.agreement = metrics.max_rel_diff(m, ref)
            if res.agreement > AGREE_REL:
                notes.append(f'graph and in-process differ by {res.agreement:.3g} (relative)')
        if on_result is not None:
            on_result(res)
        if it.label not in keep:
            res.record = None
        results.append(res)
        say(f'[{i + 1}/{len(items)}] {it.label}: {mode}, total IAE '
            f'{m["iae"]["total"]:.4f}, CI {m["chattering_index"]:.3g}, '
            f'{wall:.1f} s wall')
    return results
