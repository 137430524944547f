"""Tests of comanwalk.search.rlpf: Algorithm 1, its statistics, determinism, state, niching,
arguments."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from comanwalk.search.rlpf import RLPF
from comanwalk.search.weights import NICHING, TRANSFORMS

BOX2 = [(-1.0, 3.0), (10.0, 10.5)]


def make(bounds=BOX2, **kw) -> RLPF:
    """A small optimizer on BOX2; keyword arguments override the defaults."""
    return RLPF(bounds, **{**dict(n_init=6, noise0=0.1, decay=0.98, max_particles=8, seed=0), **kw})


def sphere(th: np.ndarray) -> np.ndarray:
    """A smooth test reward, maximal at the centre of BOX2, negative elsewhere."""
    return -(((th - np.array([1.0, 10.25])) / np.array([4.0, 0.5])) ** 2).sum(axis=1)


def drive(opt: RLPF, f, n_total: int, batch: int = 1) -> np.ndarray:
    """Ask/tell until n_total trials; returns every asked point in trial order."""
    out = []
    while opt.n_asked < n_total:
        th = opt.ask(min(batch, n_total - opt.n_asked))
        opt.tell(th, f(th))
        out.append(th)
    return np.vstack(out)


# ------------------------------------------------------------------------------ Algorithm 1


def test_points_stay_inside_the_bounds_even_with_huge_noise():
    # noise0 = 3 ranges: nearly every perturbation leaves the box and is folded back.
    opt = make(noise0=3.0, decay=1.0)
    pts = drive(opt, sphere, 400, batch=3)
    low, high = opt.bounds[:, 0], opt.bounds[:, 1]
    assert np.all(pts >= low) and np.all(pts <= high)
    # Reflection really happened: the unfolded steps would have left the box.
    assert np.std(pts[6:, 0]) > 0.2 * (high[0] - low[0])


@pytest.mark.parametrize("seed", [0, 1])
def test_points_outside_are_reflected(seed):
    """A perturbation follows the normal distribution folded into [0, 1] at both faces.

    With reflection at 0 and 1 the images of x are 2k ± x, so the CDF is
    F(x) = Σ_k Φ((2k + x − p)/s) − Φ((2k − x − p)/s). Clipping or redrawing would fail this.
    """
    s = 0.4
    opt = RLPF([(0.0, 1.0)], n_init=1, noise0=s, decay=1.0, max_particles=1, seed=seed)
    opt.tell(th := opt.ask(1), [0.0])
    p = float(th[0, 0])
    x = opt.ask(4000)[:, 0]
    k = np.arange(-6, 7)[:, None]

    def cdf(v):
        v = np.atleast_1d(v)[None, :]
        return (stats.norm.cdf((2 * k + v - p) / s) - stats.norm.cdf((2 * k - v - p) / s)).sum(0)

    assert cdf(1.0)[0] == pytest.approx(1.0)
    assert stats.kstest(x, cdf).pvalue > 1e-3
    assert np.all((x > 0) & (x < 1))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_initial_trials_are_uniform(seed):
    n = 3000
    opt = RLPF(BOX2, n_init=n, noise0=0.1, decay=0.99, max_particles=n, seed=seed)
    pts = drive(opt, lambda th: np.zeros(len(th)), n, batch=7)
    for j, (lo, hi) in enumerate(BOX2):
        assert stats.kstest(pts[:, j], "uniform", args=(lo, hi - lo)).pvalue > 1e-3
    assert all(r.parent is None and r.noise is None for r in opt.history)


def test_uniform_phase_does_not_depend_on_batch_size():
    a = RLPF(BOX2, n_init=12, noise0=0.1, decay=0.99, max_particles=12, seed=5)
    b = RLPF(BOX2, n_init=12, noise0=0.1, decay=0.99, max_particles=12, seed=5)
    pa = drive(a, sphere, 12, batch=1)
    pb = drive(b, sphere, 12, batch=5)
    assert np.array_equal(pa, pb)


def reference_algorithm_1(f, bounds, L, eps0, lam, sigma, N, seed, g):
    """Algorithm 1 written out as a plain loop (batch 1), the same draw order as RLPF."""
    rng = np.random.default_rng(seed)
    low, high = np.asarray(bounds, float).T
    span = high - low
    S_theta, S_R, S_id, asked = [], [], [], []
    for i in range(1, L + 1):
        th = low + span * rng.random(2)
        S_theta.append(th), S_R.append(f(th[None])[0]), S_id.append(i), asked.append(th)
    for n in range(L + 1, N + 1):
        w = g(np.asarray(S_R))
        h = np.cumsum(w / w.sum())
        z = 1.0 - rng.random()
        k = next(i for i in range(len(h)) if h[i] >= z or i == len(h) - 1)
        eps = eps0 * lam ** (n - L - 1)
        th = S_theta[k] + rng.standard_normal(2) * eps * span
        th = np.where(th < low, 2 * low - th, th)  # one fold is enough for small noise
        th = np.where(th > high, 2 * high - th, th)
        asked.append(th)
        S_theta.append(th), S_R.append(f(th[None])[0]), S_id.append(n)
        if len(S_theta) > sigma:
            gw = g(np.asarray(S_R))
            j = min(range(len(gw)), key=lambda i: (gw[i], S_R[i], S_id[i]))
            del S_theta[j], S_R[j], S_id[j]
    return np.asarray(asked), np.asarray(S_theta)


@pytest.mark.parametrize(
    ("name", "g"),
    [
        ("rank", lambda r: stats.rankdata(r)),
        ("shift", lambda r: r - r.min() if np.ptp(r) > 0 else np.ones_like(r)),
    ],
)
def test_batch_one_is_algorithm_1(name, g):
    args = dict(L=5, eps0=0.05, lam=0.97, sigma=7, N=80, seed=3)
    ref_asked, ref_S = reference_algorithm_1(sphere, BOX2, g=g, **args)
    opt = RLPF(BOX2, n_init=5, noise0=0.05, decay=0.97, max_particles=7, seed=3, transform=name)
    asked = drive(opt, sphere, 80, batch=1)
    np.testing.assert_allclose(asked, ref_asked, rtol=0, atol=1e-12)
    np.testing.assert_allclose(opt.particles, ref_S, rtol=0, atol=1e-12)


@pytest.mark.parametrize("niching", [None, "rtr", "sharing"])
def test_cap_always_holds(niching):
    opt = make(n_init=5, max_particles=9, niching=niching)
    for _ in range(60):
        th = opt.ask(2)
        opt.tell(th, sphere(th))
        assert len(opt.particles) == min(opt.n_told, 9)
        assert opt.particle_rewards.shape == (len(opt.particles),)


def test_faithful_set_is_the_best_sigma_trials():
    opt = make(n_init=5, max_particles=9)
    drive(opt, sphere, 150, batch=2)
    told = sorted(opt.history, key=lambda r: -r.reward)[:9]
    assert sorted(r.trial for r in told) == opt.particle_trials.tolist()


def test_removal_ties_drop_the_oldest():
    opt = RLPF([(0, 1)], n_init=3, noise0=0.1, decay=1.0, max_particles=3, seed=0)
    opt.tell(opt.ask(3), [1.0, 1.0, 2.0])
    opt.tell(th := opt.ask(1), [1.0])  # ties trials 1 and 2 at the bottom: trial 1 goes
    assert opt.particle_trials.tolist() == [2, 3, 4]
    opt.tell(th := opt.ask(1), [0.5])  # the newcomer is the worst: it goes
    assert opt.particle_trials.tolist() == [2, 3, 4]
    assert th.shape == (1, 1)


def test_noise_follows_the_decay_schedule():
    L, eps0, lam, n = 10, 0.02, 0.999, 4000
    bounds = [(0.0, 1.0), (-10.0, 10.0)]
    span = np.array([1.0, 20.0])
    opt = RLPF(bounds, n_init=L, noise0=eps0, decay=lam, max_particles=L, seed=11)
    opt.tell(th := opt.ask(L), sphere(th))
    parents = dict(zip(opt.particle_trials.tolist(), opt.particles, strict=True))
    pts = opt.ask(n)  # one batch: every point perturbs one of the L particles
    trials = np.asarray(opt.last_trials)
    noise = np.asarray(opt.last_noise, dtype=float)
    np.testing.assert_allclose(noise, eps0 * lam ** (trials - L - 1), rtol=1e-12)
    assert noise[0] == eps0
    par = np.asarray([parents[p] for p in opt.last_parents])
    z = (pts - par) / (noise[:, None] * span)  # should be N(0, 1)
    # Away from the bounds only: parents within 8 std of a face could have been reflected.
    lo = (par - np.array([0.0, -10.0])) / span
    far = (np.minimum(lo, 1 - lo) > 8 * noise[:, None]).all(axis=1)
    assert far.mean() > 0.5
    zf = z[far]
    assert stats.kstest(zf.ravel(), "norm").pvalue > 1e-3
    for chunk in np.array_split(np.flatnonzero(far), 4):  # noise falls by e^-1 per chunk
        assert abs(z[chunk].std() - 1.0) < 0.06
        measured = np.sqrt(np.mean(((pts - par)[chunk] / span) ** 2))
        expected = np.sqrt(np.mean(noise[chunk] ** 2))
        assert measured == pytest.approx(expected, rel=0.06)


def expected_weights(name: str, r: np.ndarray) -> np.ndarray:
    """Independent formulas for the named transforms (see TRANSFORMS)."""
    lo, hi = r.min(), r.max()
    if name == "identity":
        return r - min(lo, 0.0)
    if name == "shift":
        return r - lo
    if name == "rank":
        return stats.rankdata(r)
    if name == "exp":
        return np.exp((r - hi) / (0.25 * (hi - lo)))
    if name == "power":
        return ((r - lo) / (hi - lo)) ** 2
    raise AssertionError(name)


@pytest.mark.parametrize("name", sorted(TRANSFORMS))
@pytest.mark.parametrize("rewards", [[-3, 0, 1, 2, 5, 5, 7, 10], [4, 1, 2, 9, 3, 3, 8, 6.5]])
def test_parents_are_selected_in_proportion_to_g(name, rewards):
    r = np.asarray(rewards, dtype=float)
    opt = RLPF([(0, 1)] * 2, n_init=8, noise0=1e-3, decay=1.0, max_particles=8, seed=7,
               transform=name)  # fmt: skip
    opt.tell(opt.ask(8), r)
    w = expected_weights(name, r)
    np.testing.assert_allclose(opt.particle_weights, w / w.sum(), rtol=1e-12)
    opt.ask(20000)
    counts = np.bincount(np.asarray(opt.last_parents) - 1, minlength=8)
    positive = w > 0
    assert np.all(counts[~positive] == 0)  # a zero-weight particle is never picked
    exp = counts.sum() * w[positive] / w[positive].sum()
    assert stats.chisquare(counts[positive], exp).pvalue > 1e-3


def test_all_zero_weights_fall_back_to_uniform_selection():
    opt = RLPF([(0, 1)], n_init=5, noise0=1e-3, decay=1.0, max_particles=5, seed=1,
               transform=lambda r: np.zeros_like(r))  # fmt: skip
    opt.tell(opt.ask(5), [1.0, 2.0, 3.0, 4.0, 5.0])
    opt.ask(10000)
    counts = np.bincount(np.asarray(opt.last_parents) - 1, minlength=5)
    assert stats.chisquare(counts).pvalue > 1e-3
    # Equal rewards under "shift" also give all-zero weights.
    opt = RLPF([(0, 1)], n_init=3, noise0=1e-3, decay=1.0, max_particles=3, transform="shift")
    opt.tell(opt.ask(3), [2.0, 2.0, 2.0])
    np.testing.assert_allclose(opt.particle_weights, 1 / 3)


def test_negative_rewards_work_with_every_transform():
    for name in TRANSFORMS:
        opt = make(transform=name)
        drive(opt, lambda th: sphere(th) - 1e3, 40, batch=2)
        assert np.all(opt.particle_weights >= 0) and opt.particle_weights.sum() == pytest.approx(1)


@pytest.mark.parametrize(
    ("fn", "match"),
    [
        (lambda r: -np.ones_like(r), "finite and >= 0"),
        (lambda r: np.full_like(r, np.nan), "finite and >= 0"),
        (lambda r: np.ones(len(r) + 1), "shape"),
    ],
)
def test_callable_transform_is_validated(fn, match):
    opt = make(n_init=3, max_particles=3, transform=fn)
    opt.tell(th := opt.ask(3), sphere(th))
    with pytest.raises(ValueError, match=f"transform.*{match}"):
        opt.ask(1)


def test_callable_transform_elementwise():
    opt = make(transform=np.exp)
    drive(opt, sphere, 30)
    r = opt.particle_rewards
    np.testing.assert_allclose(opt.particle_weights, np.exp(r) / np.exp(r).sum())


# ------------------------------------------------------------------------------ batches


def test_batch_straddling_n_init():
    opt = RLPF(BOX2, n_init=5, noise0=0.1, decay=0.9, max_particles=5, seed=2)
    opt.tell(th := opt.ask(2), sphere(th))
    opt.tell(th := opt.ask(2), sphere(th))
    opt.ask(2)  # trials 5 (uniform) and 6 (perturbation of a told particle)
    assert opt.last_trials == [5, 6]
    assert opt.last_parents[0] is None and opt.last_noise[0] is None
    assert opt.last_parents[1] in {1, 2, 3, 4} and opt.last_noise[1] == 0.1


def test_first_batch_larger_than_n_init_is_refused():
    opt = make(n_init=4, max_particles=4)
    with pytest.raises(ValueError, match="^n: the first batch"):
        opt.ask(5)
    assert opt.n_asked == 0
    assert opt.ask(4).shape == (4, 2)


def test_ask_before_tell_is_refused():
    opt = make()
    th = opt.ask(3)
    opt.tell(th[:1], sphere(th[:1]))
    with pytest.raises(RuntimeError, match="not fully told"):
        opt.ask(1)


def test_tell_in_any_order_and_in_parts_gives_the_same_run():
    a, b = make(seed=9), make(seed=9)
    for _ in range(25):
        ta, tb = a.ask(4), b.ask(4)
        a.tell(ta, sphere(ta))
        perm = [2, 0, 3, 1]
        b.tell(tb[perm[:1]], sphere(tb[perm[:1]]))
        assert b.pending[perm[0]].reward is not None and len(b.history) == a.n_told - 4
        b.tell(tb[perm[1:]], sphere(tb[perm[1:]]))
    assert a.history == b.history
    assert np.array_equal(a.particles, b.particles)


def test_batch_draws_from_one_set_of_weights():
    opt = make(n_init=4, max_particles=4)
    opt.tell(th := opt.ask(4), sphere(th))
    opt.ask(50)
    assert set(opt.last_parents) <= {1, 2, 3, 4}
    assert [r.generation for r in opt.pending] == [2] * 50


def test_budget():
    opt = make(n_trials=10)
    opt.tell(th := opt.ask(6), sphere(th))
    assert opt.remaining == 4
    with pytest.raises(ValueError, match="^n: .*exceed n_trials=10"):
        opt.ask(5)
    opt.tell(th := opt.ask(4), sphere(th))
    assert opt.remaining == 0 and opt.n_told == 10


# ------------------------------------------------------------------------------ determinism


def test_same_seed_same_sequence_different_seed_different():
    runs = [drive(make(seed=s), sphere, 80, batch=2) for s in (4, 4, 5)]
    assert np.array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0], runs[2])


def test_sequence_depends_on_batch_size():
    # Same stream, but a batch selects from an older S: the perturbation draws differ.
    a = drive(make(seed=4), sphere, 60, batch=1)
    b = drive(make(seed=4), sphere, 60, batch=3)
    assert np.array_equal(a[:6], b[:6]) and not np.allclose(a, b)


def test_seed_none_is_recorded_and_replayable():
    a = make(seed=None)
    pa = drive(a, sphere, 30, batch=2)
    b = make(seed=a.seed)
    assert np.array_equal(pa, drive(b, sphere, 30, batch=2))


@pytest.mark.parametrize("niching", [None, "rtr", "sharing"])
def test_restore_from_state_continues_exactly(niching):
    ref = make(niching=niching, seed=21)
    full = drive(ref, sphere, 120, batch=3)
    opt = make(niching=niching, seed=21)
    first = drive(opt, sphere, 60, batch=3)
    th = opt.ask(3)
    opt.tell(th[:1], sphere(th[:1]))  # a half-told batch is saved too
    state = json.loads(json.dumps(opt.state_dict()))
    back = RLPF.from_state(state)
    back.tell(th[1:], sphere(th[1:]))
    rest = drive(back, sphere, 120, batch=3)
    assert np.array_equal(np.vstack([first, th, rest]), full)
    assert back.history == ref.history
    assert np.array_equal(back.particles, ref.particles)


def test_restore_with_callable_transform():
    opt = make(transform=np.exp)
    drive(opt, sphere, 20)
    with pytest.raises(ValueError, match="transform"):
        RLPF.from_state(opt.state_dict())
    back = RLPF.from_state(opt.state_dict(), transform=np.exp)
    assert np.array_equal(drive(back, sphere, 40), drive(opt, sphere, 40))


@pytest.mark.parametrize("niching", [None, "rtr"])
def test_replay_from_history_continues_exactly(niching):
    ref = make(niching=niching, seed=8)
    sizes = [2, 2, 2, 3, 1] + [2] * 30
    full = []
    for n in sizes:
        th = ref.ask(n)
        ref.tell(th, sphere(th))
        full.append(th)
    # "Store" the first 20 generations, then rebuild a fresh optimizer by replaying them.
    stored = [r for r in ref.history if r.generation <= 20]
    opt = make(niching=niching, seed=8)
    for gen in range(1, 21):
        rows = [r for r in stored if r.generation == gen]
        opt.replay([r.theta for r in rows], [r.reward for r in rows])
    assert opt.history == stored
    for n in sizes[20:]:
        th = opt.ask(n)
        opt.tell(th, sphere(th))
    assert opt.history == ref.history
    assert np.array_equal(opt.particles, ref.particles)


def test_replay_with_a_different_seed_is_refused_and_harmless():
    ref = make(seed=1)
    drive(ref, sphere, 6, batch=2)
    rows = ref.history[:2]
    opt = make(seed=2)
    with pytest.raises(ValueError, match="^thetas: stored trial 1"):
        opt.replay([r.theta for r in rows], [r.reward for r in rows])
    assert opt.n_asked == 0 and opt.generation == 0
    assert np.array_equal(opt.ask(2), make(seed=2).ask(2))


def test_history_records_parents_and_noise():
    opt = make(n_init=4, max_particles=4, noise0=0.2, decay=0.9)
    drive(opt, sphere, 30, batch=2)
    h = opt.history
    assert [r.trial for r in h] == list(range(1, 31))
    assert all(r.parent is None and r.noise is None for r in h[:4])
    for r in h[4:]:
        assert 1 <= r.parent < r.trial and r.noise == pytest.approx(0.2 * 0.9 ** (r.trial - 5))
    row = h[10].as_dict()
    assert set(row) == {"trial", "generation", "theta", "reward", "parent", "noise"}
    json.dumps(row)


# ------------------------------------------------------------------------------ global search

HIMMELBLAU_OPTIMA = np.array(
    [[3.0, 2.0], [-2.805118, 3.131312], [-3.779310, -3.283186], [3.584428, -1.848126]]
)
NEAR = 0.5  # "near an optimum": within 0.5 (5 % of the range) of it
UNIFORM_SHARE = 4 * np.pi * NEAR**2 / 100.0  # share of the [-5, 5]^2 box near an optimum


def neg_himmelblau(th: np.ndarray) -> np.ndarray:
    """R = −f (all rewards ≤ 0: exercises negative rewards); four equal maxima R = 0."""
    x, y = th[:, 0], th[:, 1]
    return -((x**2 + y - 11) ** 2 + (x + y**2 - 7) ** 2)


def bimodal(th: np.ndarray) -> np.ndarray:
    """Two equal peaks at 0.25 and 0.75 on [0, 1], width 0.05."""
    x = th[:, 0]
    return np.exp(-((x - 0.25) ** 2) / 0.005) + np.exp(-((x - 0.75) ** 2) / 0.005)


# N = 300 and the recipe of comanwalk.experiments.PAPER_EXPERIMENT_DEFAULTS: L = σ = N/6,
# ε_0 = 0.1, λ ≈ 0.1^(1/(N-L)).
SEARCH = dict(n_init=50, noise0=0.1, decay=0.99, max_particles=50, n_trials=300)
SEEDS = range(10)


def himmelblau_run(seed: int, niching) -> tuple[int, float]:
    """(optima held by the final set, concentration of the last 100 asked points vs uniform)."""
    opt = RLPF([(-5, 5), (-5, 5)], seed=seed, niching=niching, **SEARCH)
    pts = drive(opt, neg_himmelblau, 300)
    d_set = np.linalg.norm(opt.particles[:, None] - HIMMELBLAU_OPTIMA[None], axis=-1)
    d_last = np.linalg.norm(pts[-100:, None] - HIMMELBLAU_OPTIMA[None], axis=-1)
    held = int((d_set < NEAR).any(axis=0).sum())
    return held, float((d_last < NEAR).any(axis=1).mean() / UNIFORM_SHARE)


def bimodal_both_held(seed: int, niching) -> bool:
    opt = RLPF([(0, 1)], seed=seed, niching=niching, **SEARCH)
    drive(opt, bimodal, 300)
    p = opt.particles[:, 0]
    return bool((np.abs(p - 0.25) < 0.1).any() and (np.abs(p - 0.75) < 0.1).any())


def test_uniform_random_search_baseline():
    """The share UNIFORM_SHARE is what uniform random search gets (checked by sampling)."""
    rng = np.random.default_rng(0)
    pts = rng.uniform(-5, 5, size=(200_000, 2))
    d = np.linalg.norm(pts[:, None] - HIMMELBLAU_OPTIMA[None], axis=-1)
    assert (d < NEAR).any(axis=1).mean() == pytest.approx(UNIFORM_SHARE, rel=0.03)


def test_faithful_rlpf_global_search():
    """Faithful Algorithm 1 (default "rank" transform, no niching), batch 1, 300 trials.

    Measured (seeds 0-9): optima held 2.8 of 4 on average (min 2; seeds 10-19: 2.6, 20-29:
    2.8), last-100 concentration 28x uniform random search (min 23x). 1-D bimodal: both modes
    held in 10 of 10 seeds (9/10 on seeds 10-19 and 20-29); with a small set (L = σ = 20,
    ε_0 = 0.1, λ = 0.98) only 2 of 10, so mode loss does happen in this faithful form.
    """
    runs = [himmelblau_run(s, None) for s in SEEDS]
    held = np.mean([h for h, _ in runs])
    conc = np.array([c for _, c in runs])
    both = sum(bimodal_both_held(s, None) for s in SEEDS)
    print(f"faithful: held {held:.1f}/4, concentration {conc.mean():.1f}x, 1-D both {both}/10")
    assert held >= 2.0
    assert conc.mean() >= 3.0 and conc.min() >= 3.0
    assert both >= 5  # loose: no collapse onto one mode in most seeds at this set size


def test_faithful_rlpf_loses_modes_with_a_small_set():
    """The crowding-out that niching fixes: L = σ = 20, λ = 0.98 (measured: 1.1/4, 1-D 2/10)."""
    small = dict(SEARCH, n_init=20, max_particles=20, decay=0.98)
    held = []
    for s in SEEDS:
        opt = RLPF([(-5, 5), (-5, 5)], seed=s, **small)
        drive(opt, neg_himmelblau, 300)
        d = np.linalg.norm(opt.particles[:, None] - HIMMELBLAU_OPTIMA[None], axis=-1)
        held.append(int((d < NEAR).any(axis=0).sum()))
    assert np.mean(held) < 2.0


def test_niching_rtr_keeps_the_modes():
    """niching="rtr" (window 3), same settings as the faithful test.

    Measured (seeds 0-9): optima held 3.8 of 4 on average (min 3; seeds 10-19: 3.7, 20-29: 4.0),
    concentration 17x (min 7x); 1-D bimodal: both modes held in 10 of 10 seeds.
    """
    runs = [himmelblau_run(s, "rtr") for s in SEEDS]
    held = np.mean([h for h, _ in runs])
    conc = np.array([c for _, c in runs])
    both = sum(bimodal_both_held(s, "rtr") for s in SEEDS)
    print(f"rtr: held {held:.1f}/4, concentration {conc.mean():.1f}x, 1-D both {both}/10")
    assert held >= 3.0
    assert conc.mean() >= 3.0 and conc.min() >= 3.0
    assert both >= 8


def test_niching_sharing_keeps_the_modes():
    """niching="sharing" (radius 0.1). Measured (seeds 0-9): 3.5 of 4, concentration 27x, 10/10."""
    runs = [himmelblau_run(s, "sharing") for s in SEEDS]
    held = np.mean([h for h, _ in runs])
    conc = np.array([c for _, c in runs])
    both = sum(bimodal_both_held(s, "sharing") for s in SEEDS)
    assert held >= 3.0
    assert conc.min() >= 3.0
    assert both >= 8


def test_rtr_with_a_window_covering_the_set_is_algorithm_1():
    a = drive(make(niching={"name": "rtr", "window": 8}), sphere, 100, batch=2)
    b = drive(make(), sphere, 100, batch=2)
    assert np.array_equal(a, b)


# ------------------------------------------------------------------------------ bad arguments

GOOD = dict(bounds=[(0, 1), (0, 1)], n_init=4, noise0=0.1, decay=0.9, max_particles=4)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (dict(bounds=[]), "^bounds"),
        (dict(bounds=[(1, 0)]), "^bounds: dimension 0 has low >= high"),
        (dict(bounds=[(0, 1), (2, 2)]), "^bounds: dimension 1"),
        (dict(bounds=[(0, np.inf)]), "^bounds: .*finite"),
        (dict(bounds=[(0, np.nan)]), "^bounds: .*finite"),
        (dict(bounds=[(0, 1, 2)]), "^bounds"),
        (dict(bounds="ab"), "^bounds"),
        (dict(n_init=0), "^n_init"),
        (dict(n_init=2.5), "^n_init"),
        (dict(n_init=5, n_trials=4, max_particles=5), "^n_init .* must not exceed n_trials"),
        (dict(n_trials=0), "^n_trials"),
        (dict(noise0=0.0), "^noise0"),
        (dict(noise0=-0.1), "^noise0"),
        (dict(noise0=np.nan), "^noise0"),
        (dict(decay=0.0), "^decay"),
        (dict(decay=1.01), "^decay"),
        (dict(max_particles=3), "^max_particles"),
        (dict(transform="softmax"), "^transform: unknown name"),
        (dict(transform={"name": "exp", "temp": 1}), "^transform: 'exp' has no parameter"),
        (dict(transform={"name": "exp", "temperature": -1}), "^transform: exp.temperature"),
        (dict(transform=3), "^transform"),
        (dict(niching="crowding"), "^niching: unknown name"),
        (dict(niching={"name": "rtr", "window": 1.5}), "^niching: rtr.window"),
        (dict(seed=-1), "^seed"),
        (dict(seed=1.5), "^seed"),
    ],
)
def test_bad_arguments_raise_value_error_naming_them(change, match):
    with pytest.raises(ValueError, match=match):
        RLPF(**{**GOOD, **change})


def test_bad_ask_and_tell_arguments():
    opt = RLPF(**GOOD, seed=0)
    for bad in (0, -1, 1.5):
        with pytest.raises(ValueError, match="^n must be"):
            opt.ask(bad)
    th = opt.ask(2)
    with pytest.raises(ValueError, match="^rewards: expected shape"):
        opt.tell(th, [1.0])
    with pytest.raises(ValueError, match="^thetas: expected shape"):
        opt.tell(th[:, :1], [1.0, 2.0])
    with pytest.raises(ValueError, match="^rewards: every reward must be finite"):
        opt.tell(th, [1.0, np.nan])
    with pytest.raises(ValueError, match="^thetas: .* is not a pending asked point"):
        opt.tell(th + 1e-9, [1.0, 2.0])
    opt.tell(th[0], 1.0)
    with pytest.raises(ValueError, match="^thetas: .* is not a pending asked point"):
        opt.tell(th[0], 1.0)  # already told
    assert opt.n_told == 0 and opt.pending[0].reward == 1.0


def test_niching_parameters_are_exposed():
    assert NICHING["rtr"] == {"window": 3} and NICHING["sharing"] == {"radius": 0.1}
    opt = RLPF(**GOOD, niching={"name": "sharing", "radius": 0.3})
    assert opt.config()["niching"] == {"name": "sharing", "radius": 0.3}
