"""comanwalk.analysis."""
