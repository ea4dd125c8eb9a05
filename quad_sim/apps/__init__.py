"""Command-line front ends of quad_sim: quad_bag_play, quad_param."""
