"""Helpers outside the simulation loop: USD animation export of rollouts (``usd_animation``)."""
