# Experiments of the paper (docs/MODEL.md 5), each by name. Not a ROS parameter file: quad_bringup
# reads it and hands each node its part as parameters. Units: [m], [s], [rad], [rad/s], [kg].
# Keys of a scenario:
#   trajectory: {kind: setpoint|circle|figure8|helix, ...shape parameters below}
#   duration [s], mass [kg] (at take-off), law, wind: {scale [-]}, tau_m [s], odom_noise,
#   odom_delay [s] (see defaults), description,
#   mass_changes: [{t: [s], mass: [kg]}, ...] scheduled payload changes of the plant (at most 4,
#   times increasing; the controller is not told; docs/MODEL.md 5.8)
# suite: named lists of scenarios run together by quad_bringup --suite NAME (quad_bsmc.suite);
#   an item is a scenario name or {scenario: NAME, params: {controller parameter: value}},
#   optionally with law:, mass: [kg] and wind: [scale] replacing the scenario's (a list: one run per value).
defaults:
  duration: 50.0            # [s] source: paper, 50 s simulation period (docs/MODEL.md 5)
  mass: 1.5                 # [kg] source: paper nominal mass
  law: bsmc                 # [-] source: paper
  wind: {scale: 0.0}        # [-] source: docs/MODEL.md 5.6 (0 = calm)
  tau_m: 0.0                # [s] source: motor lag off (docs/MODEL.md 1.6)
  odom_noise: {pos_std: 0.0, att_std: 0.0, vel_std: 0.0, rate_std: 0.0, seed: 1}  # [m, rad, m/s, rad/s, -] source: chosen (off)
  odom_delay: 0.0           # [s] source: transport delay on odometry, off (chosen)
trajectories:
  setpoint: {kind: setpoint, x: 2.0, y: 2.0, z: 4.0, yaw: 0.5}                        # [m, m, m, rad] source: docs/MODEL.md 5.1
  circle:   {kind: circle, radius: 1.0, omega: 0.5, z: 3.0, yaw: 0.5}                  # [m, rad/s, m, rad] source: docs/MODEL.md 5.2
  figure8:  {kind: figure8, ax: 2.0, ay: 1.0, omega: 0.5, z: 2.0, yaw: 0.5}            # [m, m, rad/s, m, rad] source: docs/MODEL.md 5.3
  helix:    {kind: helix, radius: 1.0, omega: 0.5, vz: 0.1, yaw: 0.5}                  # [m, rad/s, m/s, rad] source: docs/MODEL.md 5.4
scenarios:
  # docs/MODEL.md 5.1-5.4: the four references at the nominal 1.5 kg, BSMC, calm
  setpoint: {trajectory: setpoint, duration: 20.0}   # [s] source: 20 s set-point run (reconstructed), docs/MODEL.md 5
  circle: {trajectory: circle}                        # [-] source: paper circle at 1.5 kg, docs/MODEL.md 5.2
  figure8: {trajectory: figure8}                      # [-] source: paper figure-of-eight at 1.5 kg, docs/MODEL.md 5.3
  helix: {trajectory: helix}                          # [-] source: paper helix at 1.5 kg, docs/MODEL.md 5.4
  # docs/MODEL.md 5.5 (Table 3): mass sweep on the circle, calm, gains unchanged
  circle_m0.5: {trajectory: circle, mass: 0.5}        # [kg] source: paper Table 3 mass sweep, docs/MODEL.md 5.5
  circle_m1.5: {trajectory: circle, mass: 1.5}        # [kg] source: paper Table 3 mass sweep, docs/MODEL.md 5.5
  circle_m6: {trajectory: circle, mass: 6.0}          # [kg] source: calm reference of the 6 kg wind runs (chosen), docs/MODEL.md 5.6
  circle_m10: {trajectory: circle, mass: 10.0}        # [kg] source: paper Table 3 mass sweep, docs/MODEL.md 5.5
  circle_m15: {trajectory: circle, mass: 15.0}        # [kg] source: paper Table 3 mass sweep, docs/MODEL.md 5.5
  circle_m12: {trajectory: circle, mass: 12.0}        # [kg] source: calm reference of the 12 kg wind runs (chosen), docs/MODEL.md 5.6
  circle_m18: {trajectory: circle, mass: 18.0}        # [kg] source: paper Table 3 mass sweep, docs/MODEL.md 5.5
  # docs/MODEL.md 5.6 (Table 4): wind gusts at scale 0.25..1.0 on the circle at 1.5 kg, and with
  # the payloads 0.5 / 6 / 12 kg (the paper: with wind the vehicle handles 0.5-12 kg)
  wind_0.25: {trajectory: circle, wind: {scale: 0.25}}        # [-] source: wind scale, paper Table 4, docs/MODEL.md 5.6
  wind_0.5: {trajectory: circle, wind: {scale: 0.5}}          # [-] source: wind scale, paper Table 4, docs/MODEL.md 5.6
  wind_0.75: {trajectory: circle, wind: {scale: 0.75}}        # [-] source: wind scale, paper Table 4, docs/MODEL.md 5.6
  wind_1.0: {trajectory: circle, wind: {scale: 1.0}}          # [-] source: wind scale, paper Table 4, docs/MODEL.md 5.6
  wind_m0.5_0.25: {trajectory: circle, mass: 0.5, wind: {scale: 0.25}}  # [kg, -] source: mass with wind, docs/MODEL.md 5.6
  wind_m0.5_0.5: {trajectory: circle, mass: 0.5, wind: {scale: 0.5}}    # [kg, -] source: mass with wind, docs/MODEL.md 5.6
  wind_m0.5_0.75: {trajectory: circle, mass: 0.5, wind: {scale: 0.75}}  # [kg, -] source: mass with wind, docs/MODEL.md 5.6
  wind_m0.5_1.0: {trajectory: circle, mass: 0.5, wind: {scale: 1.0}}    # [kg, -] source: mass with wind, docs/MODEL.md 5.6
  wind_m6_0.25: {trajectory: circle, mass: 6.0, wind: {scale: 0.25}}    # [kg, -] source: mass with wind, docs/MODEL.md 5.6
  wind_m6_0.5: {trajectory: circle, mass: 6.0, wind: {scale: 0.5}}      # [kg, -] source: mass with wind, docs/MODEL.md 5.6
  wind_m6_0.75: {trajectory: circle, mass: 6.0, wind: {scale: 0.75}}    # [kg, -] source: mass with wind, docs/MODEL.md 5.6
  wind_m6_1.0: {trajectory: circle, mass: 6.0, wind: {scale: 1.0}}      # [kg, -] source: mass with wind, docs/MODEL.md 5.6
  wind_m12_0.25: {trajectory: circle, mass: 12.0, wind: {scale: 0.25}}  # [kg, -] source: mass with wind, docs/MODEL.md 5.6
  wind_m12_0.5: {trajectory: circle, mass: 12.0, wind: {scale: 0.5}}    # [kg, -] source: mass with wind, docs/MODEL.md 5.6
  wind_m12_0.75: {trajectory: circle, mass: 12.0, wind: {scale: 0.75}}  # [kg, -] source: mass with wind, docs/MODEL.md 5.6
  wind_m12_1.0: {trajectory: circle, mass: 12.0, wind: {scale: 1.0}}    # [kg, -] source: mass with wind, docs/MODEL.md 5.6
  # docs/MODEL.md 5.7 (Table 5, Fig. 14): BSC / SMC / BSMC on the circle at 1.5 kg and at 12 kg
  compare_bsc: {trajectory: circle, mass: 1.5, law: bsc}            # [kg, -] source: paper Table 5 / Fig. 14, docs/MODEL.md 5.7
  compare_smc: {trajectory: circle, mass: 1.5, law: smc}            # [kg, -] source: paper Table 5 / Fig. 14, docs/MODEL.md 5.7
  compare_bsmc: {trajectory: circle, mass: 1.5, law: bsmc}          # [kg, -] source: paper Table 5 / Fig. 14, docs/MODEL.md 5.7
  compare_bsc_m12: {trajectory: circle, mass: 12.0, law: bsc}       # [kg, -] source: paper Table 5 / Fig. 14, docs/MODEL.md 5.7
  compare_smc_m12: {trajectory: circle, mass: 12.0, law: smc}       # [kg, -] source: paper Table 5 / Fig. 14, docs/MODEL.md 5.7
  compare_bsmc_m12: {trajectory: circle, mass: 12.0, law: bsmc}     # [kg, -] source: paper Table 5 / Fig. 14, docs/MODEL.md 5.7
  # Beyond the paper (docs/MODEL.md 8): the limitations it names, each controller, circle, 1.5 kg.
  # Magnitudes are chosen, not from the paper: a 20 ms motor time constant, odometry noise of
  # 1 cm / 5 mrad / 2 cm/s / 10 mrad/s per 1 ms sample (seeded), a 10 ms odometry delay (and
# a 40 ms one, to bracket the delay margin).
  lag_bsc: {trajectory: circle, law: bsc, tau_m: 0.02}            # [s] source: motor lag tau_m (chosen), docs/MODEL.md 1.6
  lag_smc: {trajectory: circle, law: smc, tau_m: 0.02}            # [s] source: motor lag tau_m (chosen), docs/MODEL.md 1.6
  lag_bsmc: {trajectory: circle, law: bsmc, tau_m: 0.02}          # [s] source: motor lag tau_m (chosen), docs/MODEL.md 1.6
  noise_bsc: {trajectory: circle, law: bsc, odom_noise: &lim_noise {pos_std: 0.01, att_std: 0.005, vel_std: 0.02, rate_std: 0.01, seed: 1}}  # [m, rad, m/s, rad/s, -] source: chosen
  noise_smc: {trajectory: circle, law: smc, odom_noise: *lim_noise}  # [m, rad, m/s, rad/s, -] source: chosen
  noise_bsmc: {trajectory: circle, law: bsmc, odom_noise: *lim_noise}  # [m, rad, m/s, rad/s, -] source: chosen
  delay_bsc: {trajectory: circle, law: bsc, odom_delay: 0.01}     # [s] source: odometry delay (chosen)
  delay_smc: {trajectory: circle, law: smc, odom_delay: 0.01}     # [s] source: odometry delay (chosen)
  delay_bsmc: {trajectory: circle, law: bsmc, odom_delay: 0.01}   # [s] source: odometry delay (chosen)
  delay40_bsc: {trajectory: circle, law: bsc, odom_delay: 0.04}   # [s] source: a longer odometry delay (chosen)
  delay40_smc: {trajectory: circle, law: smc, odom_delay: 0.04}   # [s] source: a longer odometry delay (chosen)
  delay40_bsmc: {trajectory: circle, law: bsmc, odom_delay: 0.04}  # [s] source: a longer odometry delay (chosen)
  all_bsc: {trajectory: circle, law: bsc, tau_m: 0.02, odom_delay: 0.01, odom_noise: *lim_noise}  # [s, s, m, rad, m/s, rad/s, -] source: chosen, all three
  all_smc: {trajectory: circle, law: smc, tau_m: 0.02, odom_delay: 0.01, odom_noise: *lim_noise}  # [s, s, m, rad, m/s, rad/s, -] source: chosen, all three
  all_bsmc: {trajectory: circle, law: bsmc, tau_m: 0.02, odom_delay: 0.01, odom_noise: *lim_noise}  # [s, s, m, rad, m/s, rad/s, -] source: chosen, all three
  # docs/MODEL.md 5.8: payload changes in flight (issue 11), nobody tells the controller
  payload_drop: {trajectory: circle, mass: 12.0, mass_changes: [{t: 20.0, mass: 1.5}]}    # [kg, s, kg] source: issue 11 (12 kg at take-off, 1.5 kg from t = 20 s)
  payload_pickup: {trajectory: circle, mass: 1.5, mass_changes: [{t: 20.0, mass: 10.0}]}  # [kg, s, kg] source: issue 11 (1.5 kg, 10 kg from t = 20 s)
wind_model:                          # docs/MODEL.md 5.6 (reconstructed; peaks = the paper's bounds)
  amplitude: [2.0, 3.0, 5.0]         # [m/s^2] source: paper, +-2 (x), +-3 (y), +-5 (z)
  frequency: [0.10, 0.08, 0.12]      # [Hz] source: docs/MODEL.md 5.6 (reconstructed)
  phase: [0.0, 1.0, 2.0]             # [rad] source: docs/MODEL.md 5.6 (reconstructed)
  gust_width: 0.1                    # [s] source: tanh edge width, docs/MODEL.md 5.6
  gust_x: [10.0, 14.0, 30.0, 33.0]   # [s] source: +1 on [10,14), -1 on [30,33), docs/MODEL.md 5.6
  gust_y: [15.0, 20.0, 35.0, 38.0]   # [s] source: +1 on [15,20), -1 on [35,38), docs/MODEL.md 5.6
  gust_z: [20.0, 24.0, 40.0, 43.0]   # [s] source: +1 on [20,24), -1 on [40,43), docs/MODEL.md 5.6
suite:
  paper:                             # quad_bringup --suite paper (quad_bsmc.suite)
    setpoint: [setpoint]                                # [-] source: docs/MODEL.md 5.1
    trajectories: [circle, figure8, helix]              # [-] source: docs/MODEL.md 5.2-5.4
    mass: [circle_m0.5, circle_m1.5, circle_m6, circle_m10, circle_m12, circle_m15, circle_m18]  # [-] source: docs/MODEL.md 5.5 (+ 6 and 12 kg of 5.6)
    wind: [wind_0.25, wind_0.5, wind_0.75, wind_1.0, wind_m0.5_0.25, wind_m0.5_0.5, wind_m0.5_0.75, wind_m0.5_1.0, wind_m6_0.25, wind_m6_0.5, wind_m6_0.75, wind_m6_1.0, wind_m12_0.25, wind_m12_0.5, wind_m12_0.75, wind_m12_1.0]  # [-] source: docs/MODEL.md 5.6
    compare: [compare_bsc, compare_smc, compare_bsmc, compare_bsc_m12, compare_smc_m12, compare_bsmc_m12]  # [-] source: docs/MODEL.md 5.7
    nominal_mass: [{scenario: compare_smc_m12, params: {ctrl_mass: false}}, {scenario: compare_bsmc_m12, params: {ctrl_mass: false}}]  # [-] source: the other reading of docs/MODEL.md 2.9 (m_hat = 1.5 kg)
    limitations: [lag_bsc, lag_smc, lag_bsmc, noise_bsc, noise_smc, noise_bsmc, delay_bsc, delay_smc, delay_bsmc, delay40_bsc, delay40_smc, delay40_bsmc, all_bsc, all_smc, all_bsmc]  # [-] source: docs/MODEL.md 8 (beyond the paper)
  beyond:                            # quad_bringup --suite beyond --in-process (issue 11, docs/MODEL.md 2.10, 5.8)
    # each case for absmc, BSMC fed by the KF baseline, and BSMC, BSC, SMC told (ctrl_mass: true) and not told
    mass_circle:                                                                                                       # [kg] source: issue 11, unknown mass 0.5..18 kg
      - {scenario: circle, mass: &beyond_masses [0.5, 1.5, 3.0, 6.0, 10.0, 12.0, 15.0, 18.0], law: [bsmc, bsc, smc]}    # [kg] source: issue 11 (told)
      - {scenario: circle, mass: *beyond_masses, law: [bsmc, bsc, smc, absmc], params: {ctrl_mass: false}}             # [kg] source: issue 11 (not told)
      - {scenario: circle, mass: *beyond_masses, law: bsmc, params: {ctrl_mass: false, mass_estimator: kf}}            # [kg] source: issue 11 (KF baseline)
    mass_figure8:                                                                                                      # [kg] source: issue 11, the figure-eight
      - {scenario: figure8, mass: *beyond_masses, law: [bsmc, bsc, smc]}                                               # [kg] source: issue 11 (told)
      - {scenario: figure8, mass: *beyond_masses, law: [bsmc, bsc, smc, absmc], params: {ctrl_mass: false}}            # [kg] source: issue 11 (not told)
      - {scenario: figure8, mass: *beyond_masses, law: bsmc, params: {ctrl_mass: false, mass_estimator: kf}}           # [kg] source: issue 11 (KF baseline)
    cases:                                                                                                             # [-] source: issue 11: 12 kg in full wind, 10 kg under noise_bsmc's odometry noise
      - {scenario: wind_m12_1.0, law: [bsmc, bsc, smc]}                                                                 # [-] source: issue 11 (told)
      - {scenario: wind_m12_1.0, law: [bsmc, bsc, smc, absmc], params: {ctrl_mass: false}}                              # [-] source: issue 11 (not told)
      - {scenario: wind_m12_1.0, law: bsmc, params: {ctrl_mass: false, mass_estimator: kf}}                             # [-] source: issue 11 (KF baseline)
      - {scenario: noise_bsmc, mass: 10.0, law: [bsmc, bsc, smc]}                                                       # [kg] source: issue 11 (told)
      - {scenario: noise_bsmc, mass: 10.0, law: [bsmc, bsc, smc, absmc], params: {ctrl_mass: false}}                    # [kg] source: issue 11 (not told)
      - {scenario: noise_bsmc, mass: 10.0, law: bsmc, params: {ctrl_mass: false, mass_estimator: kf}}                   # [kg] source: issue 11 (KF baseline)
    payload:                                                                                                           # [-] source: issue 11, payload changes in flight (told = the take-off mass)
      - {scenario: payload_drop, law: [bsmc, bsc, smc]}                                                                 # [-] source: issue 11 (told at take-off)
      - {scenario: payload_drop, law: [bsmc, bsc, smc, absmc], params: {ctrl_mass: false}}                              # [-] source: issue 11 (not told)
      - {scenario: payload_drop, law: bsmc, params: {ctrl_mass: false, mass_estimator: kf}}                             # [-] source: issue 11 (KF baseline)
      - {scenario: payload_pickup, law: [bsmc, bsc, smc]}                                                               # [-] source: issue 11 (told at take-off)
      - {scenario: payload_pickup, law: [bsmc, bsc, smc, absmc], params: {ctrl_mass: false}}                            # [-] source: issue 11 (not told)
      - {scenario: payload_pickup, law: bsmc, params: {ctrl_mass: false, mass_estimator: kf}}                           # [-] source: issue 11 (KF baseline)
    map:                                                                                                               # [kg, -] source: issue 11 robustness map, mass 0.5..20 kg x wind scale 0..1.5 on the circle
      - {scenario: circle, mass: &map_masses [0.5, 1.0, 1.5, 3.0, 6.0, 10.0, 12.0, 15.0, 18.0, 20.0], wind: &map_winds [0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5], law: [bsmc, bsc, smc]}  # [kg, -] source: issue 11 (told)
      - {scenario: circle, mass: *map_masses, wind: *map_winds, law: [bsmc, bsc, smc, absmc], params: {ctrl_mass: false}}    # [kg, -] source: issue 11 (not told)
      - {scenario: circle, mass: *map_masses, wind: *map_winds, law: bsmc, params: {ctrl_mass: false, mass_estimator: kf}}   # [kg, -] source: issue 11 (KF baseline)
