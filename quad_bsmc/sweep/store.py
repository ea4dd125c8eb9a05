"""
results.jsonl of a sweep: one JSON object per line, one line per cell, appended by the
client alone as cells come back. A line is written whole and flushed to disk with its chunk;
a run stopped by anything (Ctrl-C, SIGKILL, power) leaves complete lines and at most a
torn last one, which load() cuts off, so that a rerun appends after the last complete cell.
"""

import json
import os

from quad_bsmc.sweep.grid import KEY_FIELDS, row_key
from quad_sim.cli import json_text
from quad_sim.config import ConfigError

RESULTS = 'results.jsonl'


def load(path):
    """
    Return the complete rows of a results.jsonl ([] if there is none), cutting off a torn
    last line (one without its newline).

    :raises ConfigError: a complete line that is not a cell's JSON object
    """
    try:
        with open(path, 'rb') as f:
            data = f.read()
    except FileNotFoundError:
        return []
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read: {exc.strerror}') from None
    end = data.rfind(b'\n') + 1
    if end < len(data):
        with open(path, 'r+b') as f:
            f.truncate(end)
    rows = []
    for i, line in enumerate(data[:end].splitlines(), 1):
        try:
            row = json.loads(line)
            row_key(row)
        except (ValueError, TypeError, KeyError):
            raise ConfigError(f'{path}: line {i}: not a cell of quad_sweep (a JSON object '
                              f'with {", ".join(KEY_FIELDS)})') from None
        rows.append(row)
    return rows


def append(f, rows):
    """Append rows (dicts, see quad_sim.cli.plain) to the open file f, one line each, and
    flush them to disk."""
    f.write(''.join(json_text(r, indent=None) + '\n' for r in rows))
    f.flush()
    os.fsync(f.fileno())
