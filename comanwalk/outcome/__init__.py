"""comanwalk.outcome."""
