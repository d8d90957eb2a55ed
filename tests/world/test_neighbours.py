"""Pairs of nearby objects from the grid search are exactly those an all-pairs test finds."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pantry.world.geometry import all_last, any_last, self_cover, side_cover
from pantry.world.neighbours import all_pairs, near_pairs
from tests.conftest import examples


def brute_force(lo: np.ndarray, hi: np.ndarray, reach: float, valid: np.ndarray | None):
    """Every ordered pair i != j of objects with some box of each within `reach`, all pairs tested."""
    n_scenes, n, k = lo.shape[:3]
    found = []
    for s in range(n_scenes):
        for i in range(n):
            for j in range(n):
                if i == j or (valid is not None and not (valid[s, i] and valid[s, j])):
                    continue
                near = any(
                    all(
                        min(hi[s, i, c, a], hi[s, j, b, a]) - max(lo[s, i, c, a], lo[s, j, b, a]) >= -reach
                        for a in range(2)
                    )
                    for b in range(k)
                    for c in range(k)
                )
                if near:
                    found.append((s, i, j))
    return found


@settings(max_examples=examples(60), deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    scenes=st.integers(1, 3),
    n=st.integers(0, 25),
    k=st.integers(1, 2),
    spread=st.sampled_from([0.05, 0.5, 3.0]),
    reach=st.sampled_from([0.0, 0.03, 0.2]),
    masked=st.booleans(),
)
def test_near_pairs_are_the_brute_force_pairs(seed, scenes, n, k, spread, reach, masked) -> None:
    rng = np.random.default_rng(seed)
    # coordinates on a 1 cm grid, so that touching and exactly-reach gaps occur
    centre = np.round(rng.random((scenes, n, k, 2)) * spread, 2)
    half = np.round(rng.random((scenes, n, k, 2)) * 0.1, 2) / 2
    lo = np.concatenate([centre - half, np.zeros((scenes, n, k, 1))], axis=-1)
    hi = np.concatenate([centre + half, np.ones((scenes, n, k, 1))], axis=-1)
    valid = rng.random((scenes, n)) < 0.8 if masked else None
    s, i, j = near_pairs(lo, hi, reach, valid)
    assert list(zip(s.tolist(), i.tolist(), j.tolist())) == brute_force(lo, hi, reach, valid)


def test_one_box_per_object_and_all_pairs() -> None:
    lo = np.array([[[0.0, 0, 0], [0.15, 0, 0], [1.0, 1.0, 0]]])
    hi = lo + 0.1
    s, i, j = near_pairs(lo, hi, 0.05)  # gap 0.05 between the first two; the third is far
    assert list(zip(i.tolist(), j.tolist())) == [(0, 1), (1, 0)] and s.tolist() == [0, 0]
    every = all_pairs(1, 3)
    assert [tuple(x.tolist()) for x in every] == [(0, 0, 0, 0, 0, 0), (0, 0, 1, 1, 2, 2), (1, 2, 0, 2, 0, 1)]
    with pytest.raises(ValueError, match="reach"):
        near_pairs(lo, hi, -1.0)


@settings(max_examples=examples(40), deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 8), clearance=st.sampled_from([0.0, 0.03]))
def test_self_cover_and_short_reductions_match_numpy(seed, n, clearance) -> None:
    rng = np.random.default_rng(seed)
    lo = np.round(rng.random((3, n, 3)) * 0.3, 2)
    hi = lo + np.round(rng.random((3, n, 3)) * 0.1, 2)
    np.testing.assert_array_equal(self_cover(lo, hi, clearance), side_cover(lo, hi, lo, hi, clearance))
    flags = rng.random((4, n, 3, 4)) < 0.6
    for axis in (-1, -2, 1):
        np.testing.assert_array_equal(all_last(flags, axis), np.all(flags, axis=axis))
        np.testing.assert_array_equal(any_last(flags, axis), np.any(flags, axis=axis))
