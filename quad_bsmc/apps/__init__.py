"""Command-line front ends and orchestration: quad_bringup, quad_analyze, quad_tune, the suite, the benchmarks."""
