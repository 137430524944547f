"""Tests of comanwalk.search.clusters (DBSCAN on range-normalized coordinates), checked
against a brute-force reading of the definition (all pairwise distances at once, union-find)
and, where scikit-learn is installed, against its DBSCAN."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from comanwalk.search.clusters import Cluster, describe, find_clusters

RESULTS = Path(__file__).resolve().parents[2] / "results"

BOX = [(0.005, 0.15), (0.0, 0.10)]  # step size [m], lateral sway [m]
SPAN = np.array([0.145, 0.10])


def blobs(seed: int = 0):
    """Two tight blobs (normalized std 0.01) far apart, plus trial ids and rewards."""
    rng = np.random.default_rng(seed)
    a = np.array([0.02, 0.06]) + rng.normal(0, 0.01, (8, 2)) * SPAN
    b = np.array([0.11, 0.03]) + rng.normal(0, 0.01, (5, 2)) * SPAN
    pts = np.vstack([a, b])
    ids = np.arange(101, 114)
    rewards = np.r_[np.full(8, 1500.0), np.full(5, 1900.0)] + np.arange(13)
    return pts, ids, rewards


def test_two_separated_blobs_give_two_clusters_with_the_right_members():
    pts, ids, rewards = blobs()
    cl = find_clusters(pts, BOX, rewards=rewards, trial_ids=ids)
    assert len(cl) == 2
    # Sorted by best reward: blob b (rewards ~1900) first.
    assert cl[0].members == tuple(range(109, 114)) and cl[1].members == tuple(range(101, 109))
    assert [c.label for c in cl] == [0, 1] and [c.size for c in cl] == [5, 8]
    assert cl[0].best_trial == 113 and cl[0].best_reward == 1912.0
    np.testing.assert_allclose(cl[1].centre, pts[:8].mean(axis=0))
    np.testing.assert_allclose(cl[1].lows, pts[:8].min(axis=0))
    np.testing.assert_allclose(cl[1].highs, pts[:8].max(axis=0))


def test_a_chain_within_eps_is_one_cluster():
    # Steps of 0.06 (normalized) along the step-size axis: each point within eps = 0.08 of the
    # next, but the ends 0.6 apart.
    u = np.column_stack([np.linspace(0.1, 0.7, 11), np.full(11, 0.5)])
    pts = np.asarray(BOX)[:, 0] + u * SPAN
    cl = find_clusters(pts, BOX, trial_ids=np.arange(1, 12))
    assert len(cl) == 1 and cl[0].members == tuple(range(1, 12))
    # Break the chain: two clusters.
    cl = find_clusters(np.delete(pts, 5, axis=0), BOX, trial_ids=np.delete(np.arange(1, 12), 5))
    assert sorted(c.members for c in cl) == [(1, 2, 3, 4, 5), (7, 8, 9, 10, 11)]


def test_distance_is_range_normalized():
    # 0.05 m apart in sway (0.5 of its range) but 0.005 m apart in step size (0.034 of its range).
    pts = np.array([[0.05, 0.02], [0.05, 0.07], [0.055, 0.02]])
    cl = find_clusters(pts, BOX, trial_ids=[1, 2, 3])
    assert sorted(c.members for c in cl) == [(1, 3), (2,)]


@pytest.mark.parametrize("min_samples", [1, 2, 3])
def test_order_independence(min_samples):
    rng = np.random.default_rng(3)
    pts = np.asarray(BOX)[:, 0] + rng.random((60, 2)) * SPAN
    ids = rng.permutation(np.arange(1000, 1060))
    rewards = rng.normal(1500, 200, 60)
    ref = find_clusters(pts, BOX, rewards=rewards, trial_ids=ids, min_samples=min_samples)
    assert len(ref) > 1
    for seed in range(5):
        perm = np.random.default_rng(seed).permutation(60)
        got = find_clusters(
            pts[perm], BOX, rewards=rewards[perm], trial_ids=ids[perm], min_samples=min_samples
        )
        assert got == ref


def test_min_samples_and_noise():
    pts, ids, rewards = blobs()
    lone = np.array([[0.14, 0.095]])
    pts2, ids2 = np.vstack([pts, lone]), np.r_[ids, 500]
    rewards2 = np.r_[rewards, 1999.0]
    # Default min_samples = 1: the lone stable gait is its own cluster (and the best one).
    cl = find_clusters(pts2, BOX, rewards=rewards2, trial_ids=ids2)
    assert len(cl) == 3 and cl[0].members == (500,) and cl[0].size == 1
    # min_samples = 2: it is noise.
    cl = find_clusters(pts2, BOX, rewards=rewards2, trial_ids=ids2, min_samples=2)
    assert len(cl) == 2 and all(500 not in c.members for c in cl)


def line(u) -> np.ndarray:
    """Points at normalized step sizes u, mid sway."""
    u = np.asarray(u, dtype=float)
    return np.asarray(BOX)[:, 0] + np.column_stack([u, np.full(u.size, 0.5)]) * SPAN


def test_border_points_join_a_cluster_but_do_not_extend_it():
    # min_samples = 4: core points 0.10-0.13; 0.205 is within eps of 0.13 only (with 0.28):
    # a border point; 0.28 is within eps of the border point only: noise.
    pts = line([0.10, 0.11, 0.12, 0.13, 0.205, 0.28])
    cl = find_clusters(pts, BOX, trial_ids=[1, 2, 3, 4, 5, 6], min_samples=4)
    assert len(cl) == 1 and cl[0].members == (1, 2, 3, 4, 5)


def test_a_border_point_goes_to_its_nearest_core_point():
    # 0.205 is 0.075 from core 0.13 (cluster A) and 0.077 from core 0.282 (cluster B).
    u = [0.10, 0.11, 0.12, 0.13, 0.205, 0.282, 0.29, 0.30, 0.31]
    ids = [1, 2, 3, 4, 5, 6, 7, 8, 9]
    cl = find_clusters(line(u), BOX, trial_ids=ids, min_samples=4)
    assert sorted(c.members for c in cl) == [(1, 2, 3, 4, 5), (6, 7, 8, 9)]
    # Input order does not matter.
    cl2 = find_clusters(line(u[::-1]), BOX, trial_ids=ids[::-1], min_samples=4)
    assert cl2 == cl


def test_empty_input():
    assert find_clusters(np.empty((0, 2)), BOX) == []
    assert find_clusters([], BOX, rewards=[], trial_ids=[]) == []
    assert describe([]) == []


def test_without_rewards_and_ids():
    pts, _, _ = blobs()
    cl = find_clusters(pts, BOX)
    assert [c.size for c in cl] == [8, 5]  # largest first
    assert cl[0].members == tuple(range(8)) and cl[0].best_trial is None


def test_describe():
    pts, ids, rewards = blobs()
    cl = find_clusters(pts, BOX, rewards=rewards, trial_ids=ids)
    lines = describe(cl)
    assert len(lines) == 2
    lo, hi, mean = cl[0].lows[0], cl[0].highs[0], cl[0].centre[0]
    assert lines[0].startswith(
        f"cluster 0: 5 trials, best 1912.0 (trial 113); step_size_m {lo:.4g}-{hi:.4g} "
        f"(mean {mean:.4g}), lateral_sway_m "
    )
    with pytest.raises(ValueError, match="^names"):
        describe(find_clusters(pts, BOX), names=("a",))


def test_describe_prints_one_value_for_a_single_trial_cluster():
    pts = np.array([[0.02795, 0.0512], [0.12, 0.09], [0.1205, 0.09]])
    cl = find_clusters(pts, BOX, rewards=[1990.0, 1500.0, 1400.0], trial_ids=[7, 8, 9])
    lines = describe(cl)
    assert lines[0] == (
        "cluster 0: 1 trial, best 1990.0 (trial 7); step_size_m 0.02795, lateral_sway_m 0.0512"
    )
    # Two members with the same sway: one value there, a range for the step size.
    assert cl[1].members == (8, 9) and cl[1].centre[0] == pytest.approx(0.12025)
    assert lines[1] == (
        "cluster 1: 2 trials, best 1500.0 (trial 8); step_size_m 0.12-0.1205 "
        f"(mean {cl[1].centre[0]:.4g}), lateral_sway_m 0.09"
    )


def test_describe_writes_the_values_with_the_callers_format():
    pts = np.array([[0.0064812, 0.0512], [0.0071, 0.0512], [0.12, 0.09]])
    cl = find_clusters(pts, BOX, rewards=[1990.0, 1980.0, 1400.0], trial_ids=[7, 8, 9])
    lines = describe(cl, fmt=lambda name, v: f"{v:.4f}")
    assert lines[0] == (
        "cluster 0: 2 trials, best 1990.0 (trial 7); step_size_m 0.0065-0.0071 "
        "(mean 0.0068), lateral_sway_m 0.0512"
    )
    assert describe(cl)[0].split("; ")[1].startswith("step_size_m 0.006481-0.0071 ")


def test_cluster_is_frozen():
    c = find_clusters([[0.05, 0.05]], BOX)[0]
    assert isinstance(c, Cluster)
    with pytest.raises(AttributeError):
        c.size = 3  # type: ignore[misc]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(points=[[0.1, 0.05, 0.0]]), "^points"),
        (dict(points=[[np.nan, 0.05]]), "^points"),
        (dict(bounds=[(0.1, 0.0), (0, 1)]), "^bounds"),
        (dict(bounds=[]), "^bounds"),
        (dict(eps=0.0), "^eps"),
        (dict(eps=np.inf), "^eps"),
        (dict(min_samples=0), "^min_samples"),
        (dict(min_samples=1.5), "^min_samples"),
        (dict(trial_ids=[1, 1]), "^trial_ids: must be unique"),
        (dict(trial_ids=[1]), "^trial_ids: expected shape"),
        (dict(trial_ids=[1.5, 2.5]), "^trial_ids: must be integers"),
        (dict(rewards=[1.0]), "^rewards: expected shape"),
        (dict(rewards=[1.0, np.inf]), "^rewards: every reward"),
    ],
)
def test_bad_arguments(kwargs, match):
    args = dict(points=[[0.1, 0.05], [0.02, 0.01]], bounds=BOX)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        find_clusters(args.pop("points"), args.pop("bounds"), **args)


# -- against a brute-force reading of the definition ------------------------------------------


def brute_force(points, bounds, ids, eps=0.08, min_samples=1) -> list[tuple[int, ...]]:
    """The members of every cluster by the module docstring's definition, computed another
    way: all pairwise distances in normalized units, core points, connected
    components of core points (union-find), border points to their nearest core point
    (ties to the smaller id). Sorted member tuples, sorted."""
    ids = np.asarray(ids)
    order = np.argsort(ids)
    ids, x = ids[order], np.asarray(points, dtype=float)[order]
    lo, hi = np.asarray(bounds, dtype=float).T
    u = (x - lo) / (hi - lo)
    n = len(u)
    d = np.sqrt(((u[:, None, :] - u[None, :, :]) ** 2).sum(axis=-1))
    core = (d <= eps).sum(axis=1) >= min_samples
    parent = list(range(n))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i in range(n):
        for j in range(i + 1, n):
            if core[i] and core[j] and d[i, j] <= eps:
                parent[root(i)] = root(j)
    group = {i: root(i) for i in range(n) if core[i]}
    for i in range(n):
        if not core[i]:
            near = [j for j in range(n) if core[j] and d[i, j] <= eps]
            if near:
                group[i] = group[min(near, key=lambda j: (d[i, j], j))]
    members: dict[int, list[int]] = {}
    for i, g in group.items():
        members.setdefault(g, []).append(int(ids[i]))
    return sorted(tuple(sorted(m)) for m in members.values())


@pytest.mark.parametrize("min_samples", [1, 2, 3, 5])
def test_random_points_give_the_brute_force_clusters(min_samples):
    rng = np.random.default_rng(11)
    for k in range(5):
        pts = np.asarray(BOX)[:, 0] + rng.random((120, 2)) * SPAN
        ids = rng.permutation(np.arange(1, 121))
        got = find_clusters(pts, BOX, trial_ids=ids, min_samples=min_samples)
        ref = brute_force(pts, BOX, ids, min_samples=min_samples)
        assert sorted(c.members for c in got) == ref, k
        assert sum(c.size for c in got) == sum(len(m) for m in ref)


def _committed_runs() -> list[Path]:
    return sorted(p.parent for p in RESULTS.rglob("run.json")) if RESULTS.is_dir() else []


def test_the_stable_trials_of_every_committed_run_give_the_brute_force_clusters():
    """The clusters every command reports (stable trials, eps 0.08, min_samples 1) equal the
    connected components at distance eps, on every committed store (50 runs, 2-D and 5-D)."""
    from comanwalk.outcome.criteria import stable_mask
    from comanwalk.runs.store import load_run

    n_clusters = 0
    for d in _committed_runs():
        run = load_run(d)
        df, cfg = run.trials, run.config
        st = stable_mask(df)
        pts = df[list(cfg.gait.parameter_names)].to_numpy(dtype=float)[st]
        ids = df["trial"].to_numpy(dtype=int)[st]
        rewards = df["reward"].to_numpy(dtype=float)[st]
        got = find_clusters(pts, cfg.gait.bounds, rewards=rewards, trial_ids=ids)
        assert sorted(c.members for c in got) == brute_force(pts, cfg.gait.bounds, ids), d
        # Sorted by best reward; each best trial is its cluster's highest reward.
        best = [c.best_reward for c in got]
        assert best == sorted(best, reverse=True)
        reward_of = dict(zip(ids.tolist(), rewards.tolist(), strict=True))
        assert all(c.best_reward == max(reward_of[t] for t in c.members) for c in got)
        n_clusters += len(got)
    assert n_clusters > 0


def test_the_clusters_are_scikit_learns_dbscan_where_it_is_installed():
    """Core points and the grouping of core points are DBSCAN's (scikit-learn, when the
    optional baselines pull it in); only border points may be assigned differently."""
    cluster = pytest.importorskip("sklearn.cluster")
    rng = np.random.default_rng(5)
    for min_samples in (1, 2, 4):
        pts = np.asarray(BOX)[:, 0] + rng.random((150, 2)) * SPAN
        got = find_clusters(pts, BOX, min_samples=min_samples)
        u = (pts - np.asarray(BOX)[:, 0]) / SPAN
        db = cluster.DBSCAN(eps=0.08, min_samples=min_samples).fit(u)
        core = set(db.core_sample_indices_.tolist())
        theirs = sorted(
            tuple(sorted(i for i in core if db.labels_[i] == lab))
            for lab in set(db.labels_.tolist()) - {-1}
        )
        ours = sorted(tuple(sorted(i for i in c.members if i in core)) for c in got)
        assert ours == theirs
        assert sum(c.size for c in got) == int((db.labels_ >= 0).sum())


def test_cluster_rows_labels_each_row_and_leaves_out_unmasked_and_unknown_rows():
    """The one table form every command uses: the rows of the mask with a value of every
    column are clustered, each row gets its cluster's label, the others −1."""
    import pandas as pd

    from comanwalk.search.clusters import cluster_rows

    df = pd.DataFrame(
        {
            "trial": [5, 1, 2, 3, 4],
            "step_size_m": [0.020, 0.021, 0.120, 0.121, np.nan],
            "lateral_sway_m": [0.050, 0.051, 0.020, 0.021, 0.050],
            "reward": [1900.0, 1950.0, 1500.0, 1400.0, 1999.0],
        }
    )
    mask = np.array([True, True, True, False, True])
    clusters, labels = cluster_rows(df, ["step_size_m", "lateral_sway_m"], BOX, mask)
    assert [c.members for c in clusters] == [(1, 5), (2,)]
    assert labels.tolist() == [0, 0, 1, -1, -1]  # trial 3 masked out, trial 4 has no step
    # the same from a mapping of columns
    table = {k: df[k].to_numpy() for k in df.columns}
    again, labels2 = cluster_rows(table, ["step_size_m", "lateral_sway_m"], BOX, mask)
    assert again == clusters and labels2.tolist() == labels.tolist()
