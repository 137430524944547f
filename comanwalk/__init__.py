"""comanwalk: global policy search for stable walking gaits of the compliant humanoid COMAN.

Reproduces and extends Dallali, Kormushev, Li & Caldwell (2012), "On Global Optimization of
Walking Gaits for the Compliant Humanoid Robot, COMAN Using Reinforcement Learning".
"""

__version__ = "0.1.0"
