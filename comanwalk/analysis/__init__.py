"""What comanwalk computes from a stored run (no simulator, command line or plotting is
loaded by importing it; the figures are in :mod:`comanwalk.figures`):

- :mod:`~comanwalk.analysis.report`: the stable gaits ranked by cost of transport, their
  Pareto front of speed error against cost of transport, a summary per cluster;
- :mod:`~comanwalk.analysis.sensitivity`: how far each searched parameter may move from a
  cluster's best gait before the criterion fails (the line scan is
  :mod:`~comanwalk.analysis.scan`, its text :mod:`~comanwalk.analysis.sensitivity_text`);
- :mod:`~comanwalk.analysis.robustness`: the gaits re-simulated under model changes (the
  variants: :mod:`~comanwalk.analysis.variants`);
- :mod:`~comanwalk.analysis.export`: a logged gait's joint references as a file for the robot.
"""
