"""
The vehicle and its world: model, rotors, frames, trajectories, disturbances, sensors, config
and scenarios; bags; ROS plumbing; the plant, trajectory and recorder nodes; replay and the
process supervisor. Imports nothing of quad_bsmc (test/test_layers.py).
"""
