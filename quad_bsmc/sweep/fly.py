"""
Flying cells: the work unit of a sweep, run in a worker process (this machine's or a Dask
worker's) on what the client sends it.

A cell flies in-process (quad_bsmc.closed_loop: the odometry sensor model included, so a
noise seed is a cell of its own) and is measured with quad_bsmc.metrics.extended() (its
'iae' is the object quad_analyze --json prints) and quad_bsmc.mass_estimate.estimate(), as
the suite's in-process runs are: the same cell gives the same numbers to the last bit on any
worker of the same install (fingerprint()).
"""

import functools
import hashlib
import importlib.metadata
import os
import time

from quad_bsmc import closed_loop, mass_estimate, metrics
from quad_bsmc.controllers import CONTROLLER_SPECS, default_params
from quad_sim.config import config_dir, defaults, PLANT_SPECS, validate, VEHICLE_SPECS


def vehicle_and_plant():
    """Return the 'vehicle.*' and 'plant.*' parameters of config/vehicle.yaml."""
    return (defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',)),
            defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',)))


def controller_params(overrides=None, source='controller overrides'):
    """
    Return the controller parameters: config defaults plus overrides.

    :raises ConfigError: an override that is not a valid controller parameter (naming source)
    """
    cp = default_params()
    if overrides:
        cp.update(validate(CONTROLLER_SPECS, overrides, source, require_all=False))
    return cp


def fly(scn, ctrl_params, vehicle, plant):
    """Fly scenario scn in-process; return its quad_bsmc.record.Record."""
    return closed_loop.run(scn, vehicle, plant, ctrl_params)


def measure(rec, scn):
    """Return (metrics.extended(rec), mass_estimate.estimate(rec, scn)) of a flown run."""
    return metrics.extended(rec), mass_estimate.estimate(rec, scn)


def fly_chunk(chunk):
    """
    Fly the cells of a chunk one after the other; the function a worker runs.

    :param chunk: {'vehicle': 'vehicle.*' parameters, 'plant': 'plant.*' parameters,
        'cells': [(tag, Scenario, controller parameters), ...]}
    :return: {'fingerprint': fingerprint(), 'results': [(tag, metrics, estimate, wall [s]),
        ...]}
    """
    out = []
    for tag, scn, cp in chunk['cells']:
        t0 = time.monotonic()
        m, e = measure(fly(scn, cp, chunk['vehicle'], chunk['plant']), scn)
        out.append((tag, m, e, time.monotonic() - t0))
    return {'fingerprint': fingerprint(), 'results': out}


@functools.lru_cache(maxsize=None)
def fingerprint():
    """
    Return 'quad_bsmc VERSION (HASH)' of this install: the package version and a hash of
    the source of quad_sim and quad_bsmc and of the config files, so that two installs with
    the same version but other code or constants differ.
    """
    import quad_bsmc
    import quad_sim
    h = hashlib.sha256()
    roots = [(name, os.path.dirname(pkg.__file__)) for name, pkg in
             (('quad_bsmc', quad_bsmc), ('quad_sim', quad_sim))]
    roots.append(('config', config_dir()))
    for name, root in roots:
        for dirpath, dirs, files in os.walk(root):
            dirs[:] = sorted(d for d in dirs if d != '__pycache__')
            for f in sorted(files):
                if f.endswith(('.py', '.yaml', '.xml')):
                    path = os.path.join(dirpath, f)
                    h.update(f'{name}/{os.path.relpath(path, root)}\0'.encode())
                    with open(path, 'rb') as fh:
                        h.update(fh.read())
                    h.update(b'\0')
    return f'quad_bsmc {importlib.metadata.version("quad_bsmc")} ({h.hexdigest()[:12]})'
