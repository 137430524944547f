"""comanwalk.runs."""
