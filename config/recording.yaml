# Recording: the figures quad_bringup checks before a run starts (quad_sim.recording). Not a ROS
# parameter file. Every value carries '# [unit] source: ...' on its line.
bag:
  bytes_per_sim_second: 475000  # [B/s] source: measured, make demo bag (BSMC circle 50 s, every topic, zstd chunks; README Benchmarks)
  size_margin: 2.0              # [-] source: chosen; a measured 4 s circle needs 1.1 x the figure (the whole reference_path is written at the start)
  min_free: 50000000            # [B] source: chosen; room for run_params.yaml, run_info.yaml, logs and the bag's summary
