"""Tabular Q-learning: its config, the reference loop, the compiled engine, one run, rollouts."""
