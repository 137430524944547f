"""What a trial gives and what it is worth: the :class:`.result.TrialResult` and its
statuses, the reward of eq. (4) (:mod:`.reward`) and the one classification of a trial into
outcomes (walk, creep, shuffle, stand, fall, infeasible, ...; :mod:`.criteria`)."""
