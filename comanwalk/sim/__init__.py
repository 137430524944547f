"""The simulation (paper §2.2): COMAN in PyBullet on the paper's ground, tracking a
:class:`~comanwalk.gait.trajectory.JointTrajectory`. :mod:`.config` (settings) and
:mod:`.schedule`/:mod:`.measures` (what a trial works from and measures) load no engine;
:mod:`.world` (the world and the reference step loop), :mod:`.compiled`/:mod:`.kernel` (the
compiled loop) and :mod:`.capi` (PyBullet's C API) do."""
