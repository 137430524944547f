"""What a trial gives and what it is worth: the :class:`.result.TrialResult` and its
statuses, the reward of eq. (4) (:mod:`.reward`), the one classification of a trial into
outcomes (walk, creep, shuffle, stand, fall, infeasible, ...), the one outcome reader and the
outcomes' words (:mod:`.criteria`), and the one summary of a table of trials (:mod:`.tally`)."""
