"""
The per-step record of one run, whichever way it flew (no rclpy).

quad_bsmc.closed_loop.run (in-process on the cores) and quad_bsmc.analysis.load_run (a bag of
the four-process graph, or any bag with the package's topics) both return a Record; the
metrics (quad_bsmc.metrics), the figures (quad_bsmc.plots), quad_analyze and the suite take
one. Step k is at t[k]; states use the layout of quad_sim.frames.odom_to_state: position
[m; world ENU], velocity [m/s; world ENU], ZYX Euler angles [rad], body rates [rad/s; FLU].
"""

from dataclasses import dataclass, field

import numpy as np

from quad_bsmc import control_core as cc


@dataclass
class Record:
    """
    Per-step arrays of one run.

    :param t: step times [s] (N,)
    :param meas: the state the controller was given (N, 12), decoded from odometry (with the
        scenario's odometry noise and delay, if any)
    :param ref: reference (N, 12), layout of quad_sim.trajectories
    :param att_ref: raw desired roll, pitch [rad] (N, 2)
    :param out: controller outputs (N, N_OUT), labels control_core.OUT_LABELS (a bag step
        without a controller_state message is NaN)
    :param rotor_speeds: applied rotor speeds [rad/s] (N, 4)
    :param dt: step [s]
    :param vehicle: 'vehicle.*' parameters of the run (mass and tau_m the run's)
    :param truth: true state (N, 12) in the layout of meas, or None (a bag without
        ground_truth: its odometry is the true state)
    :param disturbance: applied disturbance (N, 6) (in-process only, else None)
    :param diverged: the vehicle left the plant's flight envelope
    :param diverged_at: time of divergence [s], or None (not diverged, or not known)
    :param info: what run_info.yaml beside a bag says of the run (empty in-process)
    :param warning: one line on what of a damaged bag could not be read, or None
    :param param_events: parameter changes, list of (t [s], node, name, new value)
    :param vehicle_source: the file the vehicle parameters came from ('' = config defaults)
    :param missing: the topics a bag lacks of 'attitude_reference' (att_ref is then NaN) and
        'controller_state' (out is NaN): the metrics that need them are not available
    """

    t: np.ndarray
    meas: np.ndarray
    ref: np.ndarray
    att_ref: np.ndarray
    out: np.ndarray
    rotor_speeds: np.ndarray
    dt: float
    vehicle: dict
    truth: np.ndarray = None
    disturbance: np.ndarray = None
    diverged: bool = False
    diverged_at: float = None
    info: dict = field(default_factory=dict)
    warning: str = None
    param_events: list = field(default_factory=list)
    vehicle_source: str = ''
    missing: tuple = ()

    @property
    def state(self):
        """The true state (N, 12): truth if recorded, else meas (the metrics use it)."""
        return self.truth if self.truth is not None else self.meas

    @property
    def saturated(self):
        """Allocation saturation flags (N,) (0 where the controller output is missing)."""
        return np.nan_to_num(self.out[:, cc.O_SAT], nan=0.0)

    @property
    def rotor_cmd(self):
        """Commanded rotor speeds [rad/s] (N, 4)."""
        return self.out[:, cc.O_W:cc.O_W + 4]

    @property
    def u_desired(self):
        """U1 [N], U2..U4 [N m] the law asked for, before allocation (N, 4)."""
        return self.out[:, cc.O_U:cc.O_U + 4]

    @property
    def sliding(self):
        """Sliding variables s_x..s_psi (N, 6) (BSC: e2)."""
        return self.out[:, cc.O_S:cc.O_S + 6]
