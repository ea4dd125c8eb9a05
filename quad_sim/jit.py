"""
The package's kernel decorator: numba's njit, or, in a process whose environment has
NUMBA_DISABLE_JIT=1, the kernels as the plain Python functions they are written as, without
numba imported (this module imports nothing but os).

numba honours NUMBA_DISABLE_JIT itself: its njit then returns the function unchanged, and this
module does the same. What it adds is that such a process does not import numba at all. That
import costs 0.44-0.45 s of CPU here, and the set-up of numba's CPU target before a first
compiled kernel another 0.51-0.55 s (measured 2026-12-25, from resource.getrusage around each).
A process that runs a few kernel calls a step off the loop's path spends less than that in its
whole flight: trajectory_generator is one (quad_sim.nodes.trajectory_spec.PROCESS_ENV).

The value is read as numba reads it, an integer, 0 when unset or not a number; numba's other
source of the setting, a .numba_config.yaml in the working directory, is not read here.

A kernel meant to run both ways keeps to what plain Python computes bit for bit as numba
does: the math module's functions on floats (numba lowers math.sin and np.sin of a float to the
same libm call; NumPy's own loops may use other approximations), array indexing, + - * /.

With numba, its probe for BLAS does not import SciPy (_NoBlasProbe). When numba sets up its CPU
target, numba.np.arraymath imports scipy.linalg only to record whether np.correlate and
np.convolve may call BLAS (arraymath._HAVE_BLAS); that import is 0.34-0.35 s of CPU here
(measured 2026-12-25, after numpy and numba), in every process that runs a kernel, plant_sim
and bsmc_controller among them while the graph starts. The kernels are scalar loops and call
neither function; np.dot and np.linalg still work, as numba imports SciPy for them when one is
compiled. The probe is refused in every process, so all of them compile the same code.
"""

import os
import sys


def _disabled():
    try:
        return int(os.environ.get('NUMBA_DISABLE_JIT', '0')) != 0
    except ValueError:
        return False


JIT = not _disabled()   # False: the kernels run as Python and numba is not imported



class _NoBlasProbe:
    """
    A meta path finder refusing scipy.linalg while numba.np.arraymath runs its module code
    (before it has set _HAVE_BLAS), and nothing else: numba's probe then finds no BLAS.
    """

    @staticmethod
    def find_spec(name, path=None, target=None):
        if name == 'scipy.linalg':
            mod = sys.modules.get('numba.np.arraymath')
            if mod is not None and not hasattr(mod, '_HAVE_BLAS'):
                raise ModuleNotFoundError('scipy.linalg: not for numba\'s BLAS probe '
                                          '(quad_sim.jit)', name=name)
        return None


if JIT:
    if not any(isinstance(f, _NoBlasProbe) for f in sys.meta_path):
        sys.meta_path.insert(0, _NoBlasProbe())
    from numba import njit   # noqa: F401  (re-exported: every kernel module's decorator)
else:
    def njit(*args, **options):
        """Return the function itself, as numba's njit does under NUMBA_DISABLE_JIT."""
        if len(args) == 1 and callable(args[0]) and not options:
            return args[0]
        return lambda fn: fn
