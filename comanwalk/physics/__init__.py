"""comanwalk.physics."""
