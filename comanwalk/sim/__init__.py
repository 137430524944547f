"""comanwalk.sim.world."""
