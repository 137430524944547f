"""The stride map's simulations, as farm trials (``comanwalk stride``; the analysis is
:mod:`comanwalk.analysis.stride_map`).

Two farm trial functions (picklable callables with the signature of
:func:`comanwalk.runs.trial.run_trial`, as :class:`comanwalk.analysis.variants.VariantTrial`):

* :class:`SectionWalk` walks a gait once and captures its whole state
  (:class:`comanwalk.sim.stride.FullState`) at the start of chosen steps: the samples of the
  stride map along the walk;
* :class:`MapImages` evaluates the map: each job starts from a section state moved by one
  step along one coordinate of the map (the job's ``seed`` picks which), simulates to the
  next section and returns the image in the map's coordinates.

Both run the reference step loop (:meth:`comanwalk.sim.world.World.run_probe`), which the
compiled loop reproduces bit for bit, and return plain records (``status``, ``fell``,
``reward`` = 0 and ``speed_mps`` = 0 as the farm asks, and their own keys); a failed job is the
farm's ``failed`` record, without those keys.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from comanwalk.config import Config
from comanwalk.gait.planner import GaitPlan
from comanwalk.sim.schedule import plan_step
from comanwalk.sim.stride import FullState, Layout, Probe, lift, reduce

__all__ = ["MapImages", "SectionWalk", "gait_plan", "section_steps"]

#: Where the stride map samples a stride (``comanwalk stride --section``).
SECTIONS = ("mid-stance", "touchdown")


def gait_plan(step_size_m, sway_m, speed_mps, cfg: Config, extra=None) -> GaitPlan:
    """The gait's plan under ``cfg`` with its searched extra parameters."""
    from comanwalk.runs.trial import plan_for  # the trial path (PyBullet): not at import

    if extra:
        cfg = dataclasses.replace(cfg, gait=cfg.gait.with_values(extra))
    return plan_for(step_size_m, sway_m, speed_mps, cfg)


def section_steps(traj, cfg: Config, section: str) -> list[int]:
    """The physics steps at whose start the stride map samples the walk of ``traj``, one a
    stride: ``"touchdown"`` — the planned touchdown of the left foot (the end of each left
    swing); ``"mid-stance"`` — the middle of the following single support on the left foot
    (the middle of each right swing), where neither foot makes or breaks contact."""
    if section not in SECTIONS:
        raise ValueError(f"section must be one of {', '.join(SECTIONS)}, got {section!r}")
    if section == "touchdown":
        times = [t1 for side, _, t1 in traj.swing_intervals if side == "L"]
    else:
        times = [(t0 + t1) / 2 for side, t0, t1 in traj.swing_intervals if side == "R"]
    return [plan_step(t, cfg.sim) for t in times]


def _ok(fell: bool, **rest) -> dict:
    return {"status": "ok", "fell": bool(fell), "reward": 0.0, "speed_mps": 0.0, **rest}


@dataclass(frozen=True)
class SectionWalk:
    """Walk the gait once; the record's ``states`` holds the captured states
    (:meth:`FullState.to_dict`) at the start of each step of ``steps`` reached, ``fell`` and
    ``fall_reason`` the walk's end."""

    steps: tuple[int, ...]

    def __call__(self, step_size_m, sway_m, speed_mps, cfg, seed=None, extra=None) -> dict:
        from comanwalk.sim.world import get_world

        gp = gait_plan(step_size_m, sway_m, speed_mps, cfg, extra)
        probe = Probe(capture=frozenset(self.steps), stop=max(self.steps))
        end = get_world(cfg.sim.camera_staff).run_probe(gp.trajectory, cfg.sim, probe)
        states = [probe.states[k].to_dict() for k in sorted(probe.states)]
        return _ok(end.fell, fall_reason=end.reason, states=states)


@dataclass(frozen=True)
class MapImages:
    """Images of the stride map around the section state ``start`` (a
    :meth:`FullState.to_dict`), in the coordinates ``layout``: job ``seed`` = 2 i starts from
    z + ε s_i e_i, 2 i + 1 from z − ε s_i e_i, and −1 from z itself (z = reduce(start), s the
    layout's scales); each simulates to the start of step ``stop``. The record's ``image`` is
    the image's coordinates, or None when the walk fell or its contact set changed
    (``contact_changed``)."""

    start: dict
    layout: Layout
    stop: int
    eps: float

    def start_of(self, job: int) -> FullState:
        """The state job ``job`` starts from (module docstring)."""
        like = FullState.from_dict(self.start)
        z = reduce(like, self.layout)
        if job >= 0:
            i, sign = divmod(job, 2)
            z[i] += (-1.0 if sign else 1.0) * self.eps * self.layout.scales[i]
        return lift(z, like, self.layout)

    def __call__(self, step_size_m, sway_m, speed_mps, cfg, seed=None, extra=None) -> dict:
        from comanwalk.sim.world import get_world

        gp = gait_plan(step_size_m, sway_m, speed_mps, cfg, extra)
        probe = Probe(
            capture=frozenset({self.stop}), start=self.start_of(int(seed)), stop=self.stop
        )
        end = get_world(cfg.sim.camera_staff).run_probe(gp.trajectory, cfg.sim, probe)
        state = probe.states.get(self.stop)
        if end.fell or state is None:
            return _ok(
                True,
                fall_reason=end.reason or "did not reach the section",
                image=None,
                contact_changed=False,
            )
        if state.contact != self.layout.contact:
            return _ok(False, fall_reason="", image=None, contact_changed=True)
        return _ok(
            False, fall_reason="", image=reduce(state, self.layout).tolist(), contact_changed=False
        )
