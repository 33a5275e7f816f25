"""Balance control of the dicycle (paper eqs 1 and 20)."""
