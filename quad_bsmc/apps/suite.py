"""
The paper's experiments as one suite: run every run, write a Markdown report and figures.

    quad_bringup --suite paper [--in-process] [--out docs/results] [--only NAMES]
                 [--scheduler tcp://HOST:8786]

The runs are those of config/scenarios.yaml's suite: section, flown in-process or through the
four-process graph (quad_bsmc.suite.runner), the graph runs on this machine one after the
other or, with --scheduler, on the workers of a Dask cluster (quad_bsmc.suite.remote: the
bags come back here and are measured here); the report (README.md), results.json
(quad_bsmc.suite.report) and the figures (quad_bsmc.suite.figures) go to the output folder.
On stdout: the report's path and a summary line per run (quad_bsmc.metrics_table), or with
--json the text of results.json.

Exit codes: 0 done; 1 a run failed, or graph and in-process disagree; 2 bad input, an
unreachable scheduler or a worker that cannot fly (one line, before anything flies); 130
interrupted on the client with --scheduler (the bags that came back are kept; a local graph
run interrupted says so and exits 1).
"""

import datetime
import os
import shlex
import subprocess
import sys
import time

from quad_bsmc.metrics_table import SUMMARY, table
from quad_bsmc.suite import figures as suite_figures
from quad_bsmc.suite import beyond, report
from quad_bsmc.suite.runner import AGREE_REL, controller_params, run_items, select
from quad_bsmc.sweep.engine import EngineError
from quad_sim.cli import interruptible, UsageError
from quad_sim.config import ConfigError
from quad_sim.scenarios import load_suite


def run_suite(name='paper', mode='in-process', out='docs/results', duration=None, only=None,
              figures=True, bag_root=None, domain_id=None, progress=None, command=None,
              run_figures=True, eng=None):
    """
    Run a suite, write out/README.md, out/results.json and out/figures/; return results.

    :param mode: 'in-process' or 'graph'
    :param duration: override of every run's duration [s] (None: the scenarios')
    :param only: labels, scenario names or group names to run (None: all)
    :param bag_root: graph mode: where the bags go
    :param command: the command line to quote in the report
    :param run_figures: with figures: each run's figures too (else only the cross-run ones)
    :param eng: a Dask cluster (quad_bsmc.sweep.engine.DaskEngine) for the graph runs, or
        in-process for the robustness map (runner.run_items); the caller closes it
    :raises ConfigError: unknown suite, bad item, bad --only
    """
    if mode not in ('in-process', 'graph'):
        raise ConfigError(f'mode: {mode!r} is not in-process or graph')
    items = select(load_suite(name), only)
    for it in items:
        controller_params(it)
    say = progress or (lambda s: None)
    if mode == 'graph' and bag_root is None:
        stamp = datetime.datetime.now().strftime('%Y%m%d_%H%M%S')
        bag_root = os.path.abspath(os.path.join('bags', f'suite_{name}_{stamp}'))
    figs = {}
    fig_dir = os.path.join(out, 'figures')
    os.makedirs(out, exist_ok=True)

    def draw(res):
        os.makedirs(fig_dir, exist_ok=True)
        figs[res.label] = suite_figures.run_figures(res, fig_dir)
    t_start = time.monotonic()
    results = run_items(items, mode, duration, bag_root, domain_id, say,
                        on_result=draw if figures and run_figures else None,
                        keep=suite_figures.SUMMARY_RUNS + beyond.FIGURE_RUNS, eng=eng)
    if figures:
        os.makedirs(fig_dir, exist_ok=True)
        figs['_summary'] = suite_figures.summary_figures(results, fig_dir)
        mass_fig = beyond.estimate_figure(results, os.path.join(fig_dir, 'mass_estimate.png'))
        if mass_fig:
            figs['_summary']['mass_estimate'] = mass_fig
        map_fig = beyond.map_figure(results, os.path.join(fig_dir, 'robustness_map.png'))
        if map_fig:
            figs['_summary']['robustness_map'] = map_fig
        say(f'figures written to {fig_dir}')
    meta = {'suite': name, 'mode': mode, 'duration_override': duration,
            'date': datetime.datetime.now().isoformat(timespec='seconds'),
            'git': _git_describe(), 'wall_s': time.monotonic() - t_start,
            'runs_wall_s': float(sum(r.wall_s for r in results)), 'bag_root': bag_root,
            'cluster': eng.where if eng is not None else None,
            'command': command or 'quad_bringup ' + ' '.join(sys.argv[1:])}
    with open(os.path.join(out, 'results.json'), 'w', encoding='utf-8') as f:
        f.write(report.results_json(results, meta))
    with open(os.path.join(out, 'README.md'), 'w', encoding='utf-8') as f:
        f.write(report.report(results, meta, figs))
    return results


def _git_describe():
    try:
        here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        r = subprocess.run(['git', 'describe', '--always', '--dirty'], cwd=here,
                           capture_output=True, text=True, timeout=10)
        return r.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def summary(results):
    """Return the one-line-per-run table of a suite's results (text)."""
    return table([(r.label, dict(r.metrics, law=r.scenario.law, mass=r.scenario.mass,
                                 wind_scale=r.scenario.wind_scale)) for r in results],
                 SUMMARY, by_run=True)


def connect(address, mode, items, duration, bag_root):
    """
    Return a DaskEngine at address whose every worker runs this install and, in graph mode,
    can fly the graph; in graph mode, check that bag_root can take every run's bag. From
    here on, Ctrl-C raises KeyboardInterrupt however the process was started.

    :raises EngineError: the scheduler, a worker (one line)
    :raises UsageError: the bag folder (quad_sim.recording.check_bag_folder)
    """
    from quad_bsmc.suite import remote
    from quad_bsmc.sweep.engine import DaskEngine
    from quad_sim.recording import check_bag_folder
    interruptible()
    eng = DaskEngine(address)
    try:
        if mode == 'graph':
            remote.check_workers(eng)
            check_bag_folder(bag_root, sum(it.scenario.with_(duration=duration).duration
                                           for it in items))
    except BaseException:
        eng.close()
        raise
    return eng


def main_from_bringup(args):
    """
    Run quad_bringup --suite NAME [--in-process]; return the exit code.

    :param args: quad_bringup's parsed arguments
    """
    if args.in_process and not args.suite:
        print('quad_bringup: --in-process: needs --suite NAME', file=sys.stderr)
        return 2
    for opt, val in (('--law', args.law), ('--mass', args.mass), ('--wind', args.wind),
                     ('--params-file', args.params_file), ('--bag-name', args.bag_name)):
        if val is not None:
            print(f'quad_bringup: {opt}: does not apply to --suite (each run has its own)',
                  file=sys.stderr)
            return 2
    if args.realtime:
        print('quad_bringup: --realtime: does not apply to --suite (lockstep only)',
              file=sys.stderr)
        return 2
    if args.duration is not None and not 1e-3 <= args.duration <= 1e6:
        print(f'quad_bringup: --duration: {args.duration!r} is outside [0.001, 1e+06]',
              file=sys.stderr)
        return 2
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        print('quad_bringup: --domain-id: must be in 0..232', file=sys.stderr)
        return 2
    if args.domain_id is not None and args.scheduler:
        print('quad_bringup: --domain-id: does not apply with --scheduler (each run takes a '
              'free domain on its worker)', file=sys.stderr)
        return 2
    only = [x for x in (args.only or '').split(',') if x] or None
    mode = 'in-process' if args.in_process else 'graph'
    stamp = datetime.datetime.now().strftime('%Y%m%d_%H%M%S')
    bag_root = os.path.abspath(os.path.join(args.bag_dir, f'suite_{args.suite}_{stamp}'))
    try:
        items = select(load_suite(args.suite), only)
        for it in items:
            controller_params(it)
    except ConfigError as exc:
        print(f'quad_bringup: {exc}', file=sys.stderr)
        return 2
    quiet = args.quiet or args.json
    say = (lambda s: None) if quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    eng = None
    try:
        if args.scheduler:
            eng = connect(args.scheduler, mode, items, args.duration, bag_root)
            say(f'quad_bringup: {len(items)} runs on {eng.where}')
        results = run_suite(args.suite, mode=mode, out=args.out, duration=args.duration,
                            only=only, figures=not args.no_figures, bag_root=bag_root,
                            run_figures=not args.summary_figures,
                            domain_id=args.domain_id, progress=say,
                            command='quad_bringup ' + shlex.join(sys.argv[1:]), eng=eng)
    except (ConfigError, EngineError, UsageError) as exc:
        print(f'quad_bringup: {exc}', file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f'quad_bringup: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        if eng is None:
            raise
        print('quad_bringup: interrupted: the runs not back are cancelled' + (
            f'; the bags back are in {bag_root}' if mode == 'graph' else ''), file=sys.stderr)
        return 130
    finally:
        if eng is not None:
            eng.close(cancel=True)
    print(f'report: {os.path.abspath(os.path.join(args.out, "README.md"))}')
    if args.json:
        with open(os.path.join(args.out, 'results.json'), encoding='utf-8') as f:
            print(f.read())
    else:
        print(summary(results), end='')
    bad = [r.label for r in results if r.agreement is not None and r.agreement > AGREE_REL]
    if bad:
        print(f'quad_bringup: graph and in-process disagree on {", ".join(bad)}',
              file=sys.stderr)
        return 1
    return 0
