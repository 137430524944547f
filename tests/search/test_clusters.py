"""Tests of comanwalk.search.clusters (numpy DBSCAN on range-normalized coordinates)."""

from __future__ import annotations

import numpy as np
import pytest

from comanwalk.search.clusters import Cluster, describe, find_clusters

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
    lines = describe(find_clusters(pts, BOX, rewards=rewards, trial_ids=ids))
    assert len(lines) == 2
    assert lines[0].startswith("cluster 0: 5 trials, best 1912.0 (trial 113); step_size_m ")
    assert "lateral_sway_m" in lines[0]
    with pytest.raises(ValueError, match="^names"):
        describe(find_clusters(pts, BOX), names=("a",))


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
