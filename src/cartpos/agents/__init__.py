"""Learning agents: tabular Q-learning (reference), its schedules and state keyings."""
