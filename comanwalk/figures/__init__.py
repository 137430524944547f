"""comanwalk.figures: the paper's figures, drawn off-screen with one plotting kit.

- :mod:`~comanwalk.figures.kit`: the style, the outcome markers, :class:`FigureData` (what was
  drawn) and :func:`~comanwalk.figures.kit.new_figure` (a figure of its own, or the caller's
  axes);
- :mod:`~comanwalk.figures.rundata`: :class:`RunData`, a run as the figures see it (read by
  :func:`comanwalk.runs.store.load_run`);
- :mod:`~comanwalk.figures.search`: Figs. 7/9 (reward per trial), the achieved speed, and
  :func:`~comanwalk.figures.search.plot_run`, which writes every run figure;
- :mod:`~comanwalk.figures.landscape` (with :mod:`~comanwalk.figures.hulls` and
  :mod:`~comanwalk.figures.labels`): Figs. 8/10, the reward landscape, the clusters'
  outlines and their labels, kept off the markers;
- :mod:`~comanwalk.figures.pattern`: Fig. 4, the CoM and ZMP of a walking pattern;
- :mod:`~comanwalk.figures.html_report` (with :mod:`~comanwalk.figures.interactive`, its
  inline SVG plots): the one-page report of a run;
- :mod:`~comanwalk.figures.render`, :mod:`~comanwalk.figures.snapshots`: Fig. 6, renders of a
  re-simulated walk; :mod:`~comanwalk.figures.viewer`: the same walk in PyBullet's GUI.

Importing these modules loads neither PyBullet nor pyplot, and selects no matplotlib backend.
"""
