"""comanwalk.tools."""
