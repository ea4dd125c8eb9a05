# Gains of examples/pd_controller.py, the template of a controller of one's own (README, "Your
# own controller"). Format: ROS 2 parameter YAML (also loadable with --ros-args --params-file).
# Every value carries '# [unit] source: ...' on its line. Example only: hand-tuned on the
# default vehicle (config/vehicle.yaml) for the circle and the set-point, not for the paper.
pd_controller:
  ros__parameters:
    pos:
      kp: 4.0             # [1/s^2] source: hand-tuned, example only (position loop at 2 rad/s)
      kd: 4.0             # [1/s] source: hand-tuned, example only (damping ratio 1)
    att:
      kp: 100.0           # [1/s^2] source: hand-tuned, example only (roll/pitch loop at 10 rad/s)
      kd: 20.0            # [1/s] source: hand-tuned, example only (damping ratio 1)
    yaw:
      kp: 16.0            # [1/s^2] source: hand-tuned, example only (yaw loop at 4 rad/s)
      kd: 8.0             # [1/s] source: hand-tuned, example only (damping ratio 1)
    max_tilt: 0.5         # [rad] source: hand-tuned, example only (limit of the desired roll and pitch)
