"""Private numba kernels (plain arrays in and out; see the public wrappers)."""
