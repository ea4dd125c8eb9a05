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
"""

import os


def _disabled():
    try:
        return int(os.environ.get('NUMBA_DISABLE_JIT', '0')) != 0
    except ValueError:
        return False


JIT = not _disabled()   # False: the kernels run as Python and numba is not imported

if JIT:
    from numba import njit   # noqa: F401  (re-exported: every kernel module's decorator)
else:
    def njit(*args, **options):
        """Return the function itself, as numba's njit does under NUMBA_DISABLE_JIT."""
        if len(args) == 1 and callable(args[0]) and not options:
            return args[0]
        return lambda fn: fn
