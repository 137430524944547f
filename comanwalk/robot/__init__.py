"""comanwalk.robot."""
