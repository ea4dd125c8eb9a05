"""
Wind gusts as bounded translational disturbances (docs/MODEL.md 5.6).

    d_i(t) = scale * A_i * clip(0.5 sin(2 pi f_i t + phase_i) + 0.5 G_i(t), -1, 1),  i = x, y, z
    G_i(t) = P(t; a, b) - P(t; c, d),  P(t; a, b) = sigma(t - a) - sigma(t - b),
    sigma(tau) = (1 + tanh(tau / width)) / 2

Output (6,): d_x, d_y, d_z [m/s^2; world ENU], then three zero angular terms [rad/s^2].
The model constants live in config/scenarios.yaml under wind_model.
"""

import numpy as np

from quad_sim.jit import njit

N_WIND = 23
WIND_KEYS = ('amplitude', 'frequency', 'phase', 'gust_width', 'gust_x', 'gust_y', 'gust_z')


@njit(cache=True, error_model='numpy', inline='always')
def _pulse(t, a, b, width):
    """Return the smooth pulse sigma(t - a) - sigma(t - b) [-] (module docstring)."""
    return 0.5 * (np.tanh((t - a) / width) - np.tanh((t - b) / width))


@njit(cache=True, error_model='numpy', inline='always')
def wind_eval(wp, t, d_out):
    """
    Write the disturbance at time t [s] into d_out (6,).

    :param wp: packed wind parameters from wind_array(); wp[0] is the scale (0 = calm)
    """
    for i in range(6):
        d_out[i] = 0.0
    scale = wp[0]
    if scale == 0.0:
        return
    width = wp[10]
    for i in range(3):
        g0 = 11 + 4 * i
        gust = _pulse(t, wp[g0], wp[g0 + 1], width) - _pulse(t, wp[g0 + 2], wp[g0 + 3], width)
        v = 0.5 * np.sin(2.0 * np.pi * wp[4 + i] * t + wp[7 + i]) + 0.5 * gust
        if v > 1.0:
            v = 1.0
        elif v < -1.0:
            v = -1.0
        d_out[i] = scale * wp[1 + i] * v


def wind_array(model, scale):
    """
    Pack the wind model into the array wind_eval takes.

    :param model: dict with amplitude [m/s^2] (3), frequency [Hz] (3), phase [rad] (3),
        gust_width [s], gust_x/gust_y/gust_z: [start+, end+, start-, end-] [s]
    :param scale: magnitude factor [-] (0 = calm)
    :raises ValueError: a missing or malformed key, or a non-finite or negative scale
    """
    if not np.isfinite(scale) or scale < 0.0:
        raise ValueError(f'wind scale must be finite and >= 0, got {scale!r}')
    wp = np.zeros(N_WIND)
    wp[0] = scale
    sizes = {'amplitude': 3, 'frequency': 3, 'phase': 3, 'gust_width': 1,
             'gust_x': 4, 'gust_y': 4, 'gust_z': 4}
    offs = {'amplitude': 1, 'frequency': 4, 'phase': 7, 'gust_width': 10,
            'gust_x': 11, 'gust_y': 15, 'gust_z': 19}
    for key in WIND_KEYS:
        if key not in model:
            raise ValueError(f'wind_model: missing key {key!r}')
        v = np.atleast_1d(np.asarray(model[key], dtype=float))
        if v.shape != (sizes[key],) or not np.all(np.isfinite(v)):
            raise ValueError(f'wind_model.{key}: expected {sizes[key]} finite numbers')
        wp[offs[key]:offs[key] + sizes[key]] = v
    if wp[10] <= 0.0:
        raise ValueError('wind_model.gust_width must be > 0')
    return wp
