"""The trajectory generator (paper §3): ZMP preview control on the cart-table model
(:mod:`.preview`), the footstep plan, ZMP reference and swing paths (:mod:`.pattern`), and the
planner that turns gait parameters θ into joint reference trajectories (:mod:`.planner`,
producing a :class:`.trajectory.JointTrajectory`). No engine is imported."""
