"""Global policy search (paper §4), knowing nothing of robots: RLPF (Algorithm 1,
:mod:`.rlpf`) with its reward transformations and niching rules (:mod:`.weights`), the
baseline optimizers it is compared with (:mod:`.baselines`) and the clusters of stable
points (:mod:`.clusters`)."""
