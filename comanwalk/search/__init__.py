"""comanwalk.search."""
