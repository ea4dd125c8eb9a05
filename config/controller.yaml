# Controller gains and options for bsmc_controller (ROS 2 parameter YAML).
# Parameter names are <law>.<channel>.<gain>; every value carries '# [unit] source: ...'.
# Gain units: c1, lam, c2 [1/s]; k1 [unit of the channel / s^2] (m/s^2 or rad/s^2); k2 [1/s].
bsmc_controller:
  ros__parameters:
    law: bsmc               # [-] source: 'bsmc' (docs/MODEL.md 2), 'smc' or 'bsc' (docs/MODEL.md 3), 'absmc' (docs/MODEL.md 2.10)
    ctrl_mass: true         # [-] source: controller knows the payload mass, docs/MODEL.md 2.9
    nominal_mass: 1.5       # [kg] source: model mass when ctrl_mass is false, docs/MODEL.md 2.9
    alloc: prioritized      # [-] source: 'prioritized' or 'clip' rotor allocation, docs/MODEL.md 1.6
    xy_thrust: eq           # [-] source: 'eq' or 'actual' U1 used by the x/y laws, docs/MODEL.md 2.4
    ref_derivs: filter      # [-] source: 'filter' or 'zero' desired-angle derivatives, docs/MODEL.md 2.5
    filter_omega: 40.0      # [rad/s] source: third-order command filter bandwidth, docs/MODEL.md 2.5
    tilt_max: 0.6           # [rad] source: desired roll/pitch clamp, docs/MODEL.md 2.5
    cos_tilt_min: 0.2       # [-] source: guard cos(phi)cos(theta) >= 0.2 in U1, docs/MODEL.md 2.2
    u1_min_factor: 0.5      # [-] source: x/y laws use U1 >= 0.5 m g, docs/MODEL.md 2.4
    eps: 0.0                # [unit of s] source: boundary layer width, 0 = pure sgn (docs/MODEL.md 2.1)
    compensate_drag: false  # [-] source: drag is a lumped disturbance, docs/MODEL.md 1.5
    cross_term_cancel: false  # [-] source: optional +e1 term, docs/MODEL.md 2.6
    # mass estimate (docs/MODEL.md 2.10): law absmc's own, or mass_estimator for the others
    mass_estimator: none    # [-] source: 'none' (told mass) or 'kf' (PX4-like hover-thrust KF), docs/MODEL.md 2.10
    mass_min: 0.3           # [kg] source: lower bound of the estimate, below the lightest suite mass 0.5 kg (chosen), docs/MODEL.md 2.10
    mass_max: 22.0          # [kg] source: upper bound, 4 k omega_max^2 / g = 22.5 kg is the heaviest hover (docs/MODEL.md 4.1), docs/MODEL.md 2.10
    kf:
      process_noise: 1.0    # [1/sqrt(s)] source: relative random walk of the mass (prototype scan), docs/MODEL.md 2.10
      accel_noise_var: 32.0  # [(m/s^2)^2] source: 2 (0.02 m/s)^2 / (5 ms)^2, noise_bsmc velocity noise at the 5-step window, docs/MODEL.md 2.10
      gate: 3.0             # [SD] source: PX4 HTE_ACC_GATE default (mc_hover_thrust_estimator)
      window: 5             # [-] source: 5 control steps per fusion = 200 Hz (prototype scan), docs/MODEL.md 2.10
      sigma0: 3.0           # [kg] source: initial std, 2 x nominal mass (chosen), docs/MODEL.md 2.10
      recover_tau: 1.0      # [s] source: PX4 ZeroOrderHoverThrustEkf test-ratio low-pass time constant
      recover_ratio: 0.2    # [-] source: PX4 ZeroOrderHoverThrustEkf large-offset threshold
      recover_bump: 1000.0  # [-] source: PX4 ZeroOrderHoverThrustEkf variance bump factor
    bsmc:
      x:     {c1: 2.0, lam: 0.5, k1: 0.02, k2: 5.0}     # [1/s, 1/s, m/s^2, 1/s] source: docs/MODEL.md 2.7
      y:     {c1: 2.0, lam: 0.5, k1: 0.02, k2: 5.0}     # [1/s, 1/s, m/s^2, 1/s] source: docs/MODEL.md 2.7
      z:     {c1: 2.0, lam: 0.5, k1: 0.5, k2: 5.0}      # [1/s, 1/s, m/s^2, 1/s] source: docs/MODEL.md 2.7
      phi:   {c1: 14.0, lam: 4.0, k1: 1.0, k2: 30.0}    # [1/s, 1/s, rad/s^2, 1/s] source: docs/MODEL.md 2.7
      theta: {c1: 14.0, lam: 4.0, k1: 1.0, k2: 30.0}    # [1/s, 1/s, rad/s^2, 1/s] source: docs/MODEL.md 2.7
      psi:   {c1: 6.0, lam: 2.0, k1: 0.5, k2: 10.0}     # [1/s, 1/s, rad/s^2, 1/s] source: docs/MODEL.md 2.7
    smc:
      x:     {lam: 1.5, k1: 0.5}      # [1/s, m/s^2] source: docs/MODEL.md 3 (reconstructed)
      y:     {lam: 1.5, k1: 0.5}      # [1/s, m/s^2] source: docs/MODEL.md 3 (reconstructed)
      z:     {lam: 2.0, k1: 5.0}      # [1/s, m/s^2] source: docs/MODEL.md 3 (reconstructed)
      phi:   {lam: 10.0, k1: 15.0}    # [1/s, rad/s^2] source: docs/MODEL.md 3 (reconstructed)
      theta: {lam: 10.0, k1: 15.0}    # [1/s, rad/s^2] source: docs/MODEL.md 3 (reconstructed)
      psi:   {lam: 6.0, k1: 8.0}      # [1/s, rad/s^2] source: docs/MODEL.md 3 (reconstructed)
    bsc:
      x:     {c1: 2.0, c2: 4.0}       # [1/s, 1/s] source: docs/MODEL.md 3 (reconstructed)
      y:     {c1: 2.0, c2: 4.0}       # [1/s, 1/s] source: docs/MODEL.md 3 (reconstructed)
      z:     {c1: 2.5, c2: 4.0}       # [1/s, 1/s] source: docs/MODEL.md 3 (reconstructed)
      phi:   {c1: 16.0, c2: 25.0}     # [1/s, 1/s] source: docs/MODEL.md 3 (reconstructed)
      theta: {c1: 16.0, c2: 25.0}     # [1/s, 1/s] source: docs/MODEL.md 3 (reconstructed)
      psi:   {c1: 10.0, c2: 15.0}     # [1/s, 1/s] source: docs/MODEL.md 3 (reconstructed)
    absmc:
      gamma_s: 0.002        # [s^2/m^2] source: tracking (Lyapunov) gain, small: 0.05 destabilised all_bsmc (prototype ablation), docs/MODEL.md 2.10
      gamma_p: 50.0         # [1/s] source: prediction gain, gamma_p x 10 ms odometry delay = 0.5 < 1, docs/MODEL.md 2.10
      filter_omega: 50.0    # [rad/s] source: low-pass of force and specific force, noise_bsmc (prototype scan), docs/MODEL.md 2.10
      accel_floor: 0.5      # [m/s^2] source: prediction term off below y0, full from 2 y0 (prototype scan), docs/MODEL.md 2.10
      dead_zone: 0.1        # [m/s] source: dead zone of s_z, 3.1 x its std under noise_bsmc, docs/MODEL.md 2.10
      x:     {c1: 2.0, lam: 0.5, k1: 0.02, k2: 5.0}     # [1/s, 1/s, m/s^2, 1/s] source: the BSMC defaults, docs/MODEL.md 2.7
      y:     {c1: 2.0, lam: 0.5, k1: 0.02, k2: 5.0}     # [1/s, 1/s, m/s^2, 1/s] source: the BSMC defaults, docs/MODEL.md 2.7
      z:     {c1: 2.0, lam: 0.5, k1: 0.5, k2: 5.0}      # [1/s, 1/s, m/s^2, 1/s] source: the BSMC defaults, docs/MODEL.md 2.7
      phi:   {c1: 14.0, lam: 4.0, k1: 1.0, k2: 30.0}    # [1/s, 1/s, rad/s^2, 1/s] source: the BSMC defaults, docs/MODEL.md 2.7
      theta: {c1: 14.0, lam: 4.0, k1: 1.0, k2: 30.0}    # [1/s, 1/s, rad/s^2, 1/s] source: the BSMC defaults, docs/MODEL.md 2.7
      psi:   {c1: 6.0, lam: 2.0, k1: 0.5, k2: 10.0}     # [1/s, 1/s, rad/s^2, 1/s] source: the BSMC defaults, docs/MODEL.md 2.7
