"""Small helpers every layer uses: atomic file writes, argument checks, statistics, threads, numba."""
