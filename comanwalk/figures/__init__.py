"""comanwalk.figures."""
