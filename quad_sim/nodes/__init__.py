"""The ROS 2 nodes of the vehicle and its world: plant_sim, trajectory_generator, bag_recorder."""
