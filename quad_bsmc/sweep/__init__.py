"""
Sweeps of many in-process runs (quad_sweep, the suite's robustness map): the grid and its
cells (grid), flying a chunk of cells (fly), results.jsonl (store), the engines that hand the
chunks to this machine's cores or to a Dask cluster (engine), the tables and heat maps (maps).
"""
