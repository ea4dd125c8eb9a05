# Vehicle and plant parameters, shared by every node ('/**' matches all node names).
# Format: ROS 2 parameter YAML. Every value carries '# [unit] source: ...' on its line;
# test/test_config.py checks that no value lacks them. Sources refer to docs/MODEL.md.
/**:
  ros__parameters:
    vehicle:
      mass: 1.5           # [kg] source: paper (nominal mass), docs/MODEL.md 4.1
      g: 9.81             # [m/s^2] source: standard gravity, docs/MODEL.md 4.1
      arm_length: 0.225   # [m] source: Luukkonen 2011, docs/MODEL.md 4.1
      k_thrust: 2.98e-06  # [N s^2] source: Luukkonen 2011, docs/MODEL.md 4.1
      b_drag: 1.14e-07    # [N m s^2] source: Luukkonen 2011, docs/MODEL.md 4.1
      j_rotor: 3.357e-05  # [kg m^2] source: Luukkonen 2011, docs/MODEL.md 4.1
      ixx: 0.015564       # [kg m^2] source: Luukkonen 4.856e-3 x 1.5/0.468 (reconstructed), docs/MODEL.md 4.1
      iyy: 0.015564       # [kg m^2] source: Luukkonen 4.856e-3 x 1.5/0.468 (reconstructed), docs/MODEL.md 4.1
      izz: 0.028208       # [kg m^2] source: Luukkonen 8.801e-3 x 1.5/0.468 (reconstructed), docs/MODEL.md 4.1
      drag_x: 0.25        # [kg/s] source: Luukkonen 2011, docs/MODEL.md 4.1
      drag_y: 0.25        # [kg/s] source: Luukkonen 2011, docs/MODEL.md 4.1
      drag_z: 0.25        # [kg/s] source: Luukkonen 2011, docs/MODEL.md 4.1
      omega_max: 4300.0   # [rad/s] source: sized so 4 k omega_max^2 = 1.25 x 18 kg x g (reconstructed), docs/MODEL.md 4.1
      tau_m: 0.0          # [s] source: first-order motor lag, 0 = ideal motors (reconstructed), docs/MODEL.md 1.6
    plant:
      model: full         # [-] source: 'full' (docs/MODEL.md 1.4) or 'paper' (docs/MODEL.md 1.5)
      dt: 0.001           # [s] source: control/plant step, docs/MODEL.md 5
      substeps: 1         # [-] source: RK4 substeps per step, docs/MODEL.md 2.8 step 7
      diverge_angle: 1.5  # [rad] source: roll/pitch limit that ends a run as diverged, docs/MODEL.md 2.8
      diverge_position: 1000.0  # [m] source: position limit that ends a run as diverged (chosen)
