"""
Tests of quad_sim.jit, the kernels' decorator: numba's njit without its BLAS probe, or, with
NUMBA_DISABLE_JIT=1, the plain functions and no numba imported. Each case runs in a fresh
process, since the choice is made once, at import.
"""

import os
import subprocess
import sys

import pytest

_COMPILED = """
import sys
import numpy as np
from quad_sim.trajectories import N_REF, traj_eval, trajectory_array
kind, tp = trajectory_array('circle', {'radius': 1.0, 'omega': 0.5, 'z': 1.0, 'yaw': 0.0})
out = np.zeros(N_REF)
traj_eval(kind, tp, 0.25, out)
import numba.np.arraymath
print(type(traj_eval).__name__, 'scipy.linalg' in sys.modules, numba.np.arraymath._HAVE_BLAS)
from quad_sim.jit import njit
@njit
def dot(a, b):
    return np.dot(a, b)
print(dot(np.arange(3.0), np.arange(3.0)), 'scipy.linalg' in sys.modules)
"""

_PLAIN = """
import sys
from quad_sim import jit
from quad_sim.jit import njit
@njit
def bare(x):
    return x + 1.0
@njit(error_model='numpy', inline='always')
def with_options(x):
    return 2.0 * x
from quad_sim import trajectories
print(jit.JIT, bare(1.0), with_options(2.0), type(trajectories.traj_eval).__name__,
      'numba' in sys.modules)
"""


def _run(script, env, timeout=120):
    """Run script in a fresh interpreter with env; return its stdout's lines."""
    res = subprocess.run([sys.executable, '-P', '-c', script], env=env, capture_output=True,
                         text=True, timeout=timeout)
    assert res.returncode == 0, res.stderr
    return res.stdout.split('\n')


def test_compiled_kernels_skip_numbas_blas_probe_and_blas_still_compiles():
    """A process that ran a compiled kernel has not imported scipy.linalg (numba's probe was
    refused, _HAVE_BLAS False); a kernel calling np.dot still compiles afterwards, numba then
    importing SciPy for it, and computes 0*0 + 1*1 + 2*2."""
    env = {k: v for k, v in os.environ.items() if k != 'NUMBA_DISABLE_JIT'}
    first, second = _run(_COMPILED, env, timeout=300)[:2]
    assert first == 'CPUDispatcher False False'
    assert second == '5.0 True'


@pytest.mark.parametrize('value, jit', [('1', False), ('2', False), ('0', True), ('x', True)])
def test_disable_jit_gives_the_plain_functions_without_numba(value, jit):
    """NUMBA_DISABLE_JIT read as numba reads it (an integer, else the default 0): nonzero,
    njit returns the function itself, bare or with options, and numba is not imported."""
    out = _run(_PLAIN, dict(os.environ, NUMBA_DISABLE_JIT=value))[0].split()
    if jit:
        assert out == ['True', '2.0', '4.0', 'CPUDispatcher', 'True']
    else:
        assert out == ['False', '2.0', '4.0', 'function', 'False']
