"""Reports computed from rig logs (what `make demo` and the benchmarks print)."""
