"""
Odometry sensor model: Gaussian noise on the measured state and a transport delay (no rclpy).

Beyond the paper (docs/MODEL.md 8: limitations). Both are off by default; with both off the
odometry is bit-identical to quad_sim.frames.state_to_odom.

Noise. Standard deviations, shape (12,), in the plant-state layout of quad_sim.model:
    X..Z position [m; world ENU], VX..VZ velocity [m/s; world ENU],
    PHI..PSI ZYX Euler angles [rad], WX..WZ body rates [rad/s; body FLU].
Each step draws 12 standard normals (always all 12, in that order, whatever the std devs, so
that a seed gives the same sequence for any noise level) with numba's np.random (its own
generator, not numpy's global one), seeded once per run with seed(). The noise is added to
the measured state before it is encoded as an Odometry array (13,) (quad_sim.frames):
position, Euler angles and world velocity before encoding, body rates on the encoded rates
(identical for the 'full' plant, whose rate states are the body rates; for the 'paper' plant
the encoded rates are W_eta * eta_dot, so the noise is on body rates there too).

Delay. D = round(delay / dt) steps, a ring buffer of D + 1 Odometry arrays: at step k the
odometry of step k - D is delivered (step 0's for k < D). D = 0 delivers the input itself.

Per-step use (the in-process loop and, later, plant_sim):
    std, n_delay, seed_value = sensor_config(noise, delay, dt)
    buf = delay_buffer(n_delay); seed(seed_value)          # once per run, if noisy(std)
    measure(s, model, std, o_now)                          # every step k
    delay_odom(buf, k, o_now, o_pub)                       # o_pub is what the controller sees

numba's generator is per thread: seed and draw on the same thread (a prange batch would
need one seed per thread).
"""

import math

import numpy as np

from quad_sim.frames import N_ODOM, O_RATE, state_to_odom
from quad_sim.jit import njit
from quad_sim.model import N_STATE, PHI, VX, WX, X

NOISE_KEYS = ('pos_std', 'att_std', 'vel_std', 'rate_std')


def noise_std(noise):
    """
    Return the noise std devs (12,) in the plant-state layout from a scenario's odom_noise.

    :param noise: dict with pos_std [m], att_std [rad], vel_std [m/s], rate_std [rad/s]
        (missing keys are 0)
    :raises ValueError: a negative or non-finite value
    """
    std = np.zeros(N_STATE)
    for key, start in (('pos_std', X), ('vel_std', VX), ('att_std', PHI),
                       ('rate_std', WX)):
        v = float(noise.get(key, 0.0))
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f'odom_noise.{key}: must be finite and >= 0, got {v!r}')
        std[start:start + 3] = v
    return std


def delay_steps(delay, dt):
    """
    Return the transport delay in whole steps, D = round(delay / dt).

    :param delay: odometry delay [s] (>= 0)
    :param dt: step [s] (> 0)
    :raises ValueError: negative or non-finite delay, non-positive dt
    """
    if not (math.isfinite(delay) and delay >= 0.0):
        raise ValueError(f'odom_delay: must be finite and >= 0, got {delay!r}')
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f'dt: must be finite and > 0, got {dt!r}')
    return int(round(delay / dt))


def delay_buffer(n_delay):
    """Return an empty ring buffer (n_delay + 1, N_ODOM) for delay_odom()."""
    return np.zeros((int(n_delay) + 1, N_ODOM))


def sensor_config(noise, delay, dt):
    """
    Return (std (12,), D [steps], seed) from a scenario's odom_noise dict and odom_delay [s].

    :raises ValueError: see noise_std() and delay_steps()
    """
    return noise_std(noise), delay_steps(delay, dt), int(noise.get('seed', 0))


@njit(cache=True)
def seed(value):
    """Seed numba's generator (the one measure() draws from) on this thread."""
    np.random.seed(value)


@njit(cache=True)
def noisy(std):
    """Return True if any std dev is positive (measure() then draws)."""
    for i in range(std.shape[0]):
        if std[i] > 0.0:
            return True
    return False


@njit(cache=True)
def measure(s, model, std, o_out):
    """
    Write the Odometry array (13,) measured from the plant state s (12+,) into o_out.

    With all std devs zero this is exactly state_to_odom(s, model, o_out) (nothing drawn).

    :param model: MODEL_FULL or MODEL_PAPER (see quad_sim.frames.state_to_odom)
    :param std: noise std devs (12,), layout in the module docstring
    """
    if not noisy(std):
        state_to_odom(s, model, o_out)
        return
    n = np.empty(N_STATE)
    for i in range(N_STATE):
        n[i] = np.random.standard_normal() * std[i]
    x = np.empty(N_STATE)
    for i in range(N_STATE):
        x[i] = s[i]
    for i in range(WX):
        x[i] += n[i]
    state_to_odom(x, model, o_out)
    for i in range(3):
        o_out[O_RATE + i] += n[WX + i]


@njit(cache=True)
def delay_odom(buf, k, o_in, o_out):
    """
    Push the odometry of step k into the ring buffer and write the delayed one into o_out.

    buf has D + 1 rows (delay_buffer(D)); o_out receives the odometry of step k - D, or of
    step 0 while k < D. Steps must be pushed in order 0, 1, 2, ...

    :param k: step index (>= 0)
    """
    n = buf.shape[0]
    d = n - 1
    slot = k % n
    for i in range(N_ODOM):
        buf[slot, i] = o_in[i]
    src = 0 if k < d else (k - d) % n
    for i in range(N_ODOM):
        o_out[i] = buf[src, i]
