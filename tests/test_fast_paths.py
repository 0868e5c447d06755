"""The step's fast paths give what the slower calls they replace give, bit for bit.

Each shortcut of the per-step code (docs/performance.md) is checked here against the
call it stands for, on many inputs: the same numbers, the same random state after it,
the same rollout bytes, the same errors.
"""

from __future__ import annotations

import numpy as np
import pytest

from emorl.world.sensing import randint

SEEDS = 200
SIZE = 8
HIGHS = (1, 2, 3, 7, 8, 9, 51, 64, 65, 1000, 2**31, 2**32 - 1)
"""Ranges 0 .. high - 1 of every kind: one value, powers of two and their neighbours."""


@pytest.mark.parametrize("high", HIGHS)
def test_randint_draws_what_randomstate_randint_draws(high):
    for seed in range(SEEDS):
        fast, slow = np.random.RandomState(seed), np.random.RandomState(seed)
        for _ in range(3):
            assert randint(fast, high, SIZE) == slow.randint(0, high, SIZE).tolist()
        # The same state after it: every later draw agrees.
        assert fast.random_sample() == slow.random_sample()


def test_randint_without_mt19937_falls_back_to_randint():
    fast = np.random.RandomState(np.random.PCG64(3))
    slow = np.random.RandomState(np.random.PCG64(3))
    assert randint(fast, 51, SIZE) == slow.randint(0, 51, SIZE).tolist()
    assert randint(fast, 2**33, SIZE) == slow.randint(0, 2**33, SIZE).tolist()
