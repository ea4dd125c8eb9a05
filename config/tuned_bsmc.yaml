# GA-tuned BSMC gains, written by quad_tune (docs/MODEL.md 4.3).
# J = 2.64036 on circle:1 (20 s), best of 20 run(s), pop 50, 100 generations, seed 0
# Use: quad_bringup --scenario circle --params-file THIS_FILE
#  or: bsmc_controller --ros-args --params-file THIS_FILE
bsmc_controller:
  ros__parameters:
    law: bsmc  # [-] source: quad_tune --law
    bsmc:
      x: {c1: 2.0, lam: 0.0, k1: 0.02, k2: 5.0}  # [1/s, 1/s, m/s^2, 1/s] source: quad_tune GA
      y: {c1: 2.1905367942961766, lam: 0.0, k1: 0.02, k2: 5.0}  # [1/s, 1/s, m/s^2, 1/s] source: quad_tune GA
      z: {c1: 0.2302535301275915, lam: 3.037480298180528, k1: 0.5, k2: 5.0}  # [1/s, 1/s, m/s^2, 1/s] source: quad_tune GA
      phi: {c1: 45.96268795315855, lam: 44.27116872382239, k1: 7.259103306284434, k2: 30.0}  # [1/s, 1/s, rad/s^2, 1/s] source: quad_tune GA
      theta: {c1: 27.099002387967186, lam: 36.98054124450401, k1: 1.0, k2: 30.0}  # [1/s, 1/s, rad/s^2, 1/s] source: quad_tune GA
      psi: {c1: 8.208058167505769, lam: 0.9719964601719766, k1: 0.0, k2: 9.618419096195712}  # [1/s, 1/s, rad/s^2, 1/s] source: quad_tune GA
