"""
quad_analyze: metrics, figures and a report of one recorded run, or a comparison of two.

    quad_analyze BAG                    the metrics table (quad_bsmc.metrics, as the suite)
    quad_analyze BAG --json             one JSON object (docs/INTERFACES.md keys, SI units)
    quad_analyze BAG --plots DIR        PNG figures (quad_bsmc.plots)
    quad_analyze BAG --report R.html    a report (.html: figures embedded; .md: linked)
    quad_analyze A B                    A and B side by side with B - A

Any rosbag2 MCAP bag with the package's topics is read, also one from `ros2 bag record`
(without the run_params.yaml quad_bringup writes beside the bag, the vehicle parameters are
the config defaults, and a line says so). A bag whose writer was killed is read up to its
last complete chunk, with one line saying how much was lost. A run that diverged is marked
as such and its error integrals are not printed as if they meant something. The real-time
failsafe's changes of phase and the stale commands (run_info.yaml) are in the table, the JSON
(`failsafe_events`, `stale_commands`; null without run_info.yaml) and shaded in the figures.
"""

import argparse
import base64
import html
import os
import sys
import tempfile

import numpy as np

from quad_bsmc import metrics_table
from quad_bsmc.metrics_table import diverged_text
from quad_sim.cli import (about, EXIT_FAIL, EXIT_OK, EXIT_USAGE, interruptible, json_text,
                          UsageError, UsageParser, without_path)

PROGRESS_MIN_BYTES = 8 << 20     # show progress from this bag size on (about 15 s of run)
REPORT_KINDS = {'.md': 'md', '.markdown': 'md', '.html': 'html', '.htm': 'html'}


# --------------------------------------------------------------------------- loading
def bag_bytes(bag):
    """Return the total size of the bag's files [bytes] (0 if it has none)."""
    if os.path.isfile(bag):
        return os.path.getsize(bag)
    total = 0
    for root, _, files in os.walk(bag):
        total += sum(os.path.getsize(os.path.join(root, f)) for f in files
                     if f.endswith('.mcap'))
    return total


class Progress:
    """tqdm bars on stderr for the scan (bytes) and decode (messages) of one bag."""

    def __init__(self, label, enabled):
        """Create (no bar is shown until the first callback)."""
        self.label = label
        self.enabled = enabled
        self.bar = None
        self.phase = None

    def _bar(self, phase, total, **kw):
        from tqdm import tqdm
        if self.phase != phase:
            self.close()
            self.bar = tqdm(total=total, desc=f'{self.label}: {phase}', file=sys.stderr,
                            leave=False, dynamic_ncols=True, **kw)
            self.phase = phase
        return self.bar

    def scan(self, done, total):
        """BagReader progress callback (bytes)."""
        if self.enabled:
            bar = self._bar('scan', total, unit='B', unit_scale=True, unit_divisor=1024)
            bar.update(done - bar.n)

    def decode(self, done, total):
        """analysis.load_run decode callback (messages)."""
        if self.enabled:
            bar = self._bar('decode', total, unit='msg', unit_scale=True)
            bar.update(done - bar.n)

    def close(self):
        """Remove the bar."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def diverged_in_data(run):
    """
    Return the first time [s] at which the run passed the plant's divergence limits, or None.

    Used when the bag has no run_info.yaml (e.g. recorded by ros2 bag record): roll or pitch
    beyond plant.diverge_angle, or a position beyond plant.diverge_position (config
    defaults), or a non-finite state.
    """
    from quad_sim.config import defaults, PLANT_SPECS
    plant = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
    m = run.state
    bad = (~np.all(np.isfinite(m), axis=1)
           | (np.abs(np.nan_to_num(m[:, 6:8], nan=np.inf)) >= plant['plant.diverge_angle'])
           .any(axis=1)
           | (np.abs(np.nan_to_num(m[:, 0:3], nan=np.inf)) >= plant['plant.diverge_position'])
           .any(axis=1))
    idx = np.flatnonzero(bad)
    return float(run.t[idx[0]]) if len(idx) else None


def analyse(bag, progress=True, notes=None):
    """
    Read one bag and return (its Record, metrics dict with the extra keys of quad_analyze).

    :param notes: list to which one-line notes (recovery, defaults used) are appended
    :raises UsageError: no such bag, unreadable, or without the topics of a run
    """
    from quad_bsmc.analysis import failsafe_of, load_run, RUN_INFO
    from quad_bsmc.metrics import from_log
    from quad_sim.bag import BagError
    from quad_sim.config import ConfigError
    notes = [] if notes is None else notes
    if not os.path.exists(bag):
        raise UsageError(f'{bag}: no such bag')
    size = bag_bytes(bag)
    auto = progress is True and size >= PROGRESS_MIN_BYTES and sys.stderr.isatty()
    prog = Progress(os.path.basename(os.path.normpath(bag)), auto or progress == 'always')
    try:
        run = load_run(bag, progress=prog.scan, decode_progress=prog.decode)
    except BagError as exc:
        raise UsageError(f'{bag}: cannot read the bag: {without_path(bag, exc)}') from None
    except (ValueError, ConfigError) as exc:
        raise UsageError(about(bag, exc)) from None
    finally:
        prog.close()
    if run.warning:
        note = run.warning
        planned = run.info.get('duration')
        if isinstance(planned, (int, float)) and planned > 0:
            got = float(run.t[-1] - run.t[0] + run.dt) if len(run.t) else 0.0
            if got < planned - 0.5 * run.dt:
                note += (f'; the run was {planned:g} s, the bag holds {got:.3f} s: '
                         f'{planned - got:.3f} s lost')
        notes.append(f'{bag}: {note}')
    if not run.vehicle_source:
        notes.append(f'{bag}: no {os.path.basename("run_params.yaml")} beside the bag: '
                     'vehicle parameters are the config defaults')
    m = from_log(run)
    has_info = os.path.isfile(os.path.join(bag, RUN_INFO)) if os.path.isdir(bag) else False
    if not has_info:
        at = diverged_in_data(run)
        if at is not None:
            m['diverged'] = True
            m['diverged_at'] = at
    m['bag'] = os.path.abspath(bag)
    m['vehicle_source'] = run.vehicle_source or 'config defaults'
    m['warning'] = run.warning
    for key in ('scenario', 'law', 'mass', 'wind_scale'):
        if key in run.info:
            m[key] = run.info[key]
    m['parameter_changes'] = [{'t': t, 'node': node, 'name': name, 'value': value}
                              for t, node, name, value in run.param_events]
    m.update(failsafe_of(run.info))
    return run, m


# --------------------------------------------------------------------------- text output
def describe(m):
    """Return a one-line description of the run a metrics dict belongs to."""
    fmt = {'scenario': 'scenario {}', 'law': 'law {}', 'mass': 'mass {:g} kg',
           'wind_scale': 'wind {:g}'}
    bits = []
    for key, text in fmt.items():
        try:
            bits.append(text.format(m[key]))
        except (KeyError, ValueError, TypeError):
            pass
    return m['bag'] + (f' ({", ".join(bits)})' if bits else '')


def table(m):
    """Return the metrics table of one run as text (quad_bsmc.metrics_table)."""
    lines = [f'bag  {describe(m)}']
    if m['diverged']:
        lines.append(f'{diverged_text(m)}: the vehicle left the flight envelope; error '
                     'integrals, chattering and saturation are not meaningful and not shown')
    return ('\n'.join(lines) + '\n' + metrics_table.table([('', m)])
            + '\n'.join(_change_lines(m) + [_failsafe_line(m)]))


def _failsafe_line(m):
    return f'{"real-time failsafe":<20} {metrics_table.failsafe_text(m)}'


def _change_lines(m):
    changes = m.get('parameter_changes') or []
    if not changes:
        return [f'{"parameter changes":<20} none recorded']
    out = [f'{"parameter changes":<20} {len(changes)}']
    for c in changes:
        out.append(f'  t = {c["t"]:9.3f} s  {c["node"]}  {c["name"]} = {c["value"]}')
    return out


def comparison(ma, mb):
    """Return the side-by-side table of two runs as text (B - A, relative change)."""
    lines = [f'A  {describe(ma)}', f'B  {describe(mb)}']
    for tag, m in (('A', ma), ('B', mb)):
        if m['diverged']:
            lines.append(f'{tag}: {diverged_text(m)}: its error metrics are not meaningful')
    if abs(ma['duration_s'] - mb['duration_s']) > 0.5 * max(ma['dt'], mb['dt']):
        lines.append(f'note: A covers {ma["duration_s"]:.3f} s, B {mb["duration_s"]:.3f} s: '
                     'the error integrals are over different spans')
    lines.append(metrics_table.table([('A', ma), ('B', mb)]).rstrip('\n'))
    for tag, m in (('A', ma), ('B', mb)):
        for line in _change_lines(m) + [_failsafe_line(m)]:
            lines.append(f'{tag} {line}')
    return '\n'.join(lines)


# --------------------------------------------------------------------------- report
def write_report(path, metrics_list, labels, figures, notes):
    """
    Write a Markdown or HTML report of one or two runs.

    :param figures: {name: png path}; HTML embeds them (base64), Markdown links them
    :raises UsageError: unknown report extension or unwritable file
    """
    kind = REPORT_KINDS.get(os.path.splitext(path)[1].lower())
    if kind is None:
        raise UsageError(f'--report {path}: give a .md or .html file name')
    title = 'Run analysis' if len(labels) == 1 else 'Run comparison'
    md = [f'# {title}', '']
    for lab, m in zip(labels, metrics_list):
        md.append(f'- **{lab}**: `{describe(m)}`; vehicle parameters: {m["vehicle_source"]}')
    md.append('')
    for n in notes:
        md.append(f'> note: {n}')
    if notes:
        md.append('')
    md.extend(metrics_table.table(list(zip(labels, metrics_list)), markdown=True)
              .rstrip('\n').split('\n'))
    md.append('')
    md.append('## Parameter changes')
    md.append('')
    any_change = False
    for lab, m in zip(labels, metrics_list):
        for c in m.get('parameter_changes') or []:
            any_change = True
            md.append(f'- {lab}: t = {c["t"]:.3f} s, `{c["node"]}` `{c["name"]}` = '
                      f'`{c["value"]}`')
    if not any_change:
        md.append('none recorded')
    md.append('')
    md.append('## Real-time failsafe')
    md.append('')
    for lab, m in zip(labels, metrics_list):
        md.append(f'- {lab}: {metrics_table.failsafe_text(m)}')
    md.append('')
    if kind == 'md':
        base = os.path.dirname(os.path.abspath(path))
        for name, fig in figures.items():
            md.append(f'![{name}]({os.path.relpath(os.path.abspath(fig), base)})')
            md.append('')
        text = '\n'.join(md)
    else:
        text = _html(title, md, figures)
    try:
        with open(path, 'w', encoding='utf-8') as f:
            f.write(text)
    except OSError as exc:
        raise UsageError(f'--report {path}: cannot write: {exc.strerror}') from None


def _html(title, md_lines, figures):
    """Return a self-contained HTML page from the report lines and embedded figures."""
    body = []
    table_rows = []

    def flush_table():
        if table_rows:
            rows = [r for r in table_rows if not r.startswith('|---')]
            out = ['<table>']
            for i, r in enumerate(rows):
                cells = [c.strip() for c in r.strip('|').split('|')]
                tag = 'th' if i == 0 else 'td'
                out.append('<tr>' + ''.join(f'<{tag}>{html.escape(c)}</{tag}>'
                                            for c in cells) + '</tr>')
            out.append('</table>')
            body.append('\n'.join(out))
            table_rows.clear()
    for line in md_lines[1:]:
        if line.startswith('|'):
            table_rows.append(line)
            continue
        flush_table()
        if line.startswith('## '):
            body.append(f'<h2>{html.escape(line[3:])}</h2>')
        elif line.startswith('- '):
            body.append(f'<p>{html.escape(line[2:]).replace("**", "").replace("`", "")}</p>')
        elif line.startswith('> '):
            body.append(f'<p class="note">{html.escape(line[2:])}</p>')
        elif line:
            body.append(f'<p>{html.escape(line)}</p>')
    flush_table()
    for name, fig in figures.items():
        with open(fig, 'rb') as f:
            data = base64.b64encode(f.read()).decode('ascii')
        body.append(f'<h3>{html.escape(name)}</h3><img alt="{html.escape(name)}" '
                    f'src="data:image/png;base64,{data}">')
    style = ('body{font-family:sans-serif;max-width:60em;margin:auto}'
             'table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px;'
             'text-align:right}td:first-child{text-align:left}img{max-width:100%}'
             '.note{color:#a40}')
    return (f'<!DOCTYPE html>\n<html><head><meta charset="utf-8"><title>{title}</title>'
            f'<style>{style}</style></head><body><h1>{title}</h1>\n' + '\n'.join(body)
            + '\n</body></html>\n')


# --------------------------------------------------------------------------- command line
def parse_args(argv):
    """Parse the command line."""
    ap = UsageParser(
        prog='quad_analyze',
        description='Metrics, figures and a report of a recorded run (rosbag2 MCAP bag), '
                    'or two runs side by side.',
        epilog='examples:\n'
               '  quad_analyze bags/circle_bsmc\n'
               '  quad_analyze bags/circle_bsmc --json\n'
               '  quad_analyze bags/before bags/after --plots figs --report compare.html\n'
               'exit status: 0 success (also for a diverged run), 2 bad input, '
               '1 other failures',
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('bags', nargs='+', metavar='BAG', help='one bag, or two to compare')
    ap.add_argument('--json', action='store_true', help='print one JSON object')
    ap.add_argument('--plots', metavar='DIR', help='write PNG figures into DIR')
    ap.add_argument('--report', metavar='FILE', help='write a report (.md or .html)')
    prog = ap.add_mutually_exclusive_group()
    prog.add_argument('--progress', action='store_true',
                      help='always show progress on stderr (default: on a terminal, for '
                           'bags of 8 MiB and more)')
    prog.add_argument('--no-progress', action='store_true', help='never show progress')
    args = ap.parse_args(argv)
    if len(args.bags) > 2:
        ap.error('give one bag, or two to compare')
    if args.report and os.path.splitext(args.report)[1].lower() not in REPORT_KINDS:
        ap.error(f'--report {args.report}: give a .md or .html file name')
    return args


def run(args, out=None, err=None):
    """Run quad_analyze on parsed arguments; return the exit code."""
    out = out or sys.stdout
    err = err or sys.stderr
    progress = 'always' if args.progress else (False if args.no_progress else True)
    notes = []
    runs, mets = [], []
    for bag in args.bags:
        run_data, m = analyse(bag, progress=progress, notes=notes)
        runs.append(run_data)
        mets.append(m)
    for n in notes:
        print(f'quad_analyze: {n}', file=err)
    labels = ([os.path.basename(os.path.normpath(b)) for b in args.bags]
              if len(args.bags) == 2 else [''])
    if len(labels) == 2 and labels[0] == labels[1]:
        labels = ['A', 'B']
    figures = {}
    if args.plots or args.report:
        from quad_bsmc.plots import save_figures
        if args.plots:
            fig_dir = args.plots
        elif REPORT_KINDS[os.path.splitext(args.report)[1].lower()] == 'md':
            fig_dir = os.path.splitext(args.report)[0] + '_figures'
        else:
            fig_dir = tempfile.mkdtemp(prefix='quad_analyze_')
        try:
            figures = save_figures(list(zip(labels, runs)), fig_dir)
        except OSError as exc:
            raise UsageError(f'{fig_dir}: cannot write figures: {exc.strerror}') from None
    if args.report:
        write_report(args.report, mets, [lab or 'run' for lab in labels], figures, notes)
    if args.json:
        if len(mets) == 1:
            doc = mets[0]
        else:
            doc = {'a': mets[0], 'b': mets[1],
                   'difference': metrics_table.difference(*mets)}
        out.write(json_text(doc) + '\n')
    else:
        out.write((table(mets[0]) if len(mets) == 1 else comparison(*mets)) + '\n')
        if args.plots:
            out.write(f'figures: {", ".join(figures.values())}\n')
        if args.report:
            out.write(f'report: {args.report}\n')
    return EXIT_OK


def main(argv=None):
    """Run quad_analyze."""
    if argv is None:
        interruptible()
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        return run(args)
    except UsageError as exc:
        print(f'quad_analyze: {exc}', file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f'quad_analyze: {exc}', file=sys.stderr)
        return EXIT_FAIL
    except KeyboardInterrupt:
        print('quad_analyze: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
