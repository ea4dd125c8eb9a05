"""
Index layouts of the arrays the nodes exchange with the kernels: plain constants, no numba,
so that a process that only reads messages (bag_recorder) does not import it (measured: numba
was 0.27 s of the recorder's 0.6 s of imports, paid while the graph starts on 2 cores).

Odometry array, shape (N_ODOM,) (quad_sim.frames): position [m; world ENU] at O_POS (3),
orientation quaternion (x, y, z, w) body->world at O_QUAT (4), linear velocity [m/s; body
FLU] at O_VEL (3), angular velocity [rad/s; body FLU] at O_RATE (3).

Reference array, shape (N_REF,) (quad_sim.trajectories): position [m; world ENU] at R_P (3),
velocity [m/s] at R_V (3), acceleration [m/s^2] at R_A (3), yaw [rad] at R_PSI, yaw rate
[rad/s] at R_DPSI, yaw acceleration [rad/s^2] at R_DDPSI, jerk [m/s^3] at R_J (3), snap
[m/s^4] at R_S (3); the controllers use the first N_REF_CTRL entries.
"""

O_POS, O_QUAT, O_VEL, O_RATE = 0, 3, 7, 10
N_ODOM = 13

R_P, R_V, R_A, R_PSI, R_DPSI, R_DDPSI, R_J, R_S = 0, 3, 6, 9, 10, 11, 12, 15
N_REF = 18
N_REF_CTRL = 12
