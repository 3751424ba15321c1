"""Classical control and the proven optimum: P, PD, LQR controllers and optimal/."""
