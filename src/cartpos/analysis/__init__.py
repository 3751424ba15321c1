"""Analysis: pure functions over trajectories (metrics, criteria) and over runs (stats)."""
