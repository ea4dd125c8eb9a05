"""
quad_sweep: a grid sweep of in-process runs over scenario x law x mass x wind scale x
odometry-noise seed x controller parameter file, on this machine's cores or on a Dask
cluster (--scheduler), with resume.

    quad_sweep --scenario circle --law bsmc,absmc --mass 0.5,1.5,6,12,18 --wind 0,0.5,1.0
               --duration 20 --out DIR [--seeds N] [--params-file FILE,...]
               [--scheduler tcp://HOST:8786]

DIR/results.jsonl gets one JSON object per cell (its key fields quad_bsmc.sweep.grid
KEY_FIELDS, then every metric of quad_bsmc.metrics.extended() at the top level: 'iae' is the
object quad_analyze --json prints, 'diverged', 'bounded', ...; and 'estimate', what the model
mass did). Cells already there are skipped; a cell is written once and whole
(quad_bsmc.sweep.store). Then DIR/summary.md (per scenario: where each variant stays
bounded, the total IAE per cell; the worst of the seeds) and DIR/heatmap_<scenario>.png, and
the summary tables on stdout.

Exit codes: 0 done (diverged cells are results), 1 a chunk failed on a worker, 2 bad input, an
unreachable scheduler or a worker of another install (one line, before anything flies),
130 interrupted (results.jsonl holds the cells done: rerun the same command to complete it).
"""

import argparse
import os
import sys
import time

from quad_bsmc.sweep import engine, grid, maps, store
from quad_sim.cli import EXIT_FAIL, EXIT_OK, EXIT_USAGE, interruptible, UsageParser
from quad_sim.config import ConfigError

SUMMARY = 'summary.md'


def parse_args(argv):
    """Parse the command line."""
    ap = UsageParser(
        prog='quad_sweep',
        description='Sweep in-process runs over scenario x law x mass x wind x noise seed x '
                    'controller parameters, locally or on a Dask cluster, with resume.',
        epilog='examples:\n'
               '  quad_sweep --scenario circle --law bsmc,absmc --mass 0.5,1.5,6,12,18 '
               '--wind 0,0.5,1.0 --duration 20 --out sweeps/circle\n'
               '  quad_sweep --scenario noise_bsmc --seeds 20 --out sweeps/noise '
               '--scheduler tcp://10.0.0.1:8786\n'
               'Values are comma-separated; a value left out is the scenario\'s. Rerun the '
               'same command to complete an interrupted sweep.\n'
               'exit status: 0 done, 1 a chunk failed, 2 bad input or cluster, '
               '130 interrupted',
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--scenario', required=True, metavar='NAMES',
                    help='scenarios of config/scenarios.yaml (the trajectories)')
    ap.add_argument('--law', metavar='LAWS', help="control laws (default: the scenario's)")
    ap.add_argument('--mass', metavar='KG', help='vehicle masses [kg]')
    ap.add_argument('--wind', metavar='SCALES', help='wind scales [-] (0 calm, 1 the paper\'s)')
    ap.add_argument('--seeds', type=int, default=1, metavar='N',
                    help="odometry-noise seeds: the scenario's and the next N-1 (a scenario "
                         'with odom_noise; default 1)')
    ap.add_argument('--duration', type=float, metavar='S',
                    help="simulated time per cell [s] (default: the scenario's)")
    ap.add_argument('--params-file', metavar='FILES',
                    help="controller parameter files (ROS YAML, e.g. quad_tune's output); "
                         "'default' is config/controller.yaml's")
    ap.add_argument('--out', required=True, metavar='DIR',
                    help='folder of results.jsonl, summary.md and the heat maps')
    ap.add_argument('--scheduler', metavar='ADDRESS',
                    help='Dask scheduler, e.g. tcp://HOST:8786 (default: this machine\'s '
                         'cores, no cluster)')
    ap.add_argument('--workers', type=int, metavar='N',
                    help='without --scheduler: worker processes (default: the cores)')
    ap.add_argument('--chunk', type=int, metavar='CELLS',
                    help='cells per work unit (default: about four chunks per worker '
                         'thread, at most 32)')
    ap.add_argument('--no-figures', action='store_true', help='no heat maps')
    ap.add_argument('--quiet', action='store_true', help='no progress bar')
    args = ap.parse_args(argv)
    if args.workers is not None and args.scheduler:
        ap.error('--workers: does not apply with --scheduler (the cluster has its workers)')
    if args.workers is not None and not 1 <= args.workers <= 1024:
        ap.error(f'--workers: {args.workers} is not in 1..1024')
    if args.chunk is not None and not 1 <= args.chunk <= 100000:
        ap.error(f'--chunk: {args.chunk} is not in 1..100000')
    return args


def variant(row):
    """Return a row's variant in the maps: its law, and its parameter file if not the
    default."""
    p = row['params']
    return row['law'] if p == grid.DEFAULT_PARAMS else f'{row["law"]} + {os.path.basename(p)}'


def row_of(job, m, est):
    """Return the results.jsonl object of a flown cell."""
    return dict(job.cell.fields(), **m, estimate=est)


def summary(rows, jobs, out, figures=True):
    """
    Write DIR/summary.md and the heat maps of the grid's rows; return the summary tables
    (Markdown lines) of where each variant stays bounded, per scenario.
    """
    want = {jb.cell.key() for jb in jobs}
    rows = [r for r in rows if grid.row_key(r) in want]
    variants = list(dict.fromkeys(variant(dict(jb.cell.fields())) for jb in jobs))
    seeds = len({jb.cell.seed for jb in jobs})
    note = f'Each cell is the worst of {seeds} noise seeds.' if seeds > 1 else ''
    md, short = ['# quad_sweep summary\n'], []
    for name in dict.fromkeys(jb.cell.scenario for jb in jobs):
        pts = maps.worst([maps.Point(variant(r), r['mass'], r['wind'], r['iae']['total'],
                                     r['diverged'], r['bounded'])
                          for r in rows if r['scenario'] == name])
        fig = (maps.figure(pts, variants, os.path.join(out, f'heatmap_{name}.png'))
               if figures else None)
        md += maps.section(pts, variants, name, os.path.basename(fig) if fig else None, note)
        short += [f'{name}:', '| variant | bounded cells | masses bounded at every wind [kg] '
                  '| wind bounded at every mass |', '|---|---|---|---|']
        short += maps.bounded_rows(pts, variants) + ['']
    with open(os.path.join(out, SUMMARY), 'w', encoding='utf-8') as f:
        f.write('\n'.join(md) + '\n')
    return short


def sweep(args, out=None, err=None):
    """Run quad_sweep on parsed arguments; return the exit code."""
    out = out or sys.stdout
    err = err or sys.stderr
    jobs = grid.build(args.scenario, args.law, args.mass, args.wind, args.seeds,
                      args.duration, args.params_file)
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f'quad_sweep: --out {args.out}: {exc.strerror}') from None
    path = os.path.join(args.out, store.RESULTS)
    rows = store.load(path)
    have = {grid.row_key(r) for r in rows}
    todo = [jb for jb in jobs if jb.cell.key() not in have]
    eng = None
    if todo:
        eng = (engine.DaskEngine(args.scheduler) if args.scheduler else
               engine.LocalEngine(args.workers or os.cpu_count() or 1))
    print(f'quad_sweep: {len(jobs)} cells, {len(jobs) - len(todo)} already in {path}, '
          f'{len(todo)} to fly' + (f' on {eng.where}' if eng else ''), file=err, flush=True)
    if todo:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), unit='cell', file=err, disable=args.quiet,
                   dynamic_ncols=True)
        t0 = time.monotonic()
        try:
            with open(path, 'a', encoding='utf-8') as f:
                def write(done):
                    new = [row_of(jb, m, e) for jb, m, e, _ in done]
                    store.append(f, new)
                    rows.extend(new)
                    bar.update(len(new))
                engine.run(todo, eng, write, args.chunk)
        except KeyboardInterrupt:
            bar.close()
            eng.close(cancel=True)
            print(f'quad_sweep: interrupted: {len(rows)} of {len(jobs)} cells in {path}; rerun '
                  'the same command to fly the rest', file=err)
            return 130
        except BaseException:
            bar.close()
            eng.close(cancel=True)
            raise
        bar.close()
        eng.close()
        wall = time.monotonic() - t0
        print(f'quad_sweep: {len(todo)} cells in {wall:.1f} s ({len(todo) / wall:.2f} '
              'cells/s)', file=err)
    lines = summary(rows, jobs, args.out, figures=not args.no_figures)
    out.write('\n'.join(lines) + '\n')
    out.write(f'results: {os.path.abspath(path)}\nsummary: '
              f'{os.path.abspath(os.path.join(args.out, SUMMARY))}\n')
    return EXIT_OK


def main(argv=None):
    """Run quad_sweep."""
    if argv is None:
        interruptible()   # Ctrl-C leaves a valid partial results.jsonl, however started
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        return sweep(args)
    except (ConfigError, engine.EngineError) as exc:
        print(str(exc) if str(exc).startswith('quad_sweep:') else f'quad_sweep: {exc}',
              file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print('quad_sweep: interrupted', file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: B902  (a chunk that failed on a worker: one line)
        print(f'quad_sweep: a chunk failed: {type(exc).__name__}: {exc}', file=sys.stderr)
        return EXIT_FAIL


if __name__ == '__main__':
    sys.exit(main())
