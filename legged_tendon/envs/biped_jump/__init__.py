"""Continuous vertical jumping of the tendon biped (paper Sec. 2.4.3) and the paper's baselines."""
