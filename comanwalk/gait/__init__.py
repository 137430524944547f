"""comanwalk.gait.planner."""
