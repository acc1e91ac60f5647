"""Rows merged from chunks of episodes equal the rows of one run (what ``--ray`` relies on; no Ray needed)."""

from __future__ import annotations

import dataclasses

import pytest

from rcc_gym.errors import InvalidConfigError
from rcc_gym.evaluation import combine_chunks, evaluate, evaluate_chunk

TIMINGS = ("wall_clock_s", "filter_time_us")


def _untimed(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in TIMINGS}


@pytest.mark.parametrize("combo", [("RCC-3R-Reach-v0", "rcc", "random"), ("RCC-7R-Wall-v0", "none", "reckless")])
def test_chunks_in_any_order_give_the_row(combo) -> None:
    whole = evaluate(*combo, 3, seed=4)
    chunks = [evaluate_chunk(*combo, 2, 1, seed=4), evaluate_chunk(*combo, 0, 2, seed=4)]
    assert _untimed(combine_chunks(chunks)) == _untimed(whole)
    assert whole["episodes"] == 3 and whole["steps"] == 900


def test_chunk_episodes_are_seeded_by_their_index() -> None:
    alone = evaluate_chunk("RCC-3R-Reach-v0", "none", "random", 2, 1, seed=4).episodes[0]
    third = evaluate_chunk("RCC-3R-Reach-v0", "none", "random", 0, 3, seed=4).episodes[2]
    first = evaluate_chunk("RCC-3R-Reach-v0", "none", "random", 0, 1, seed=4).episodes[0]
    assert alone.final_distance == third.final_distance != first.final_distance
    assert alone.costs == third.costs


def test_gaps_repeats_and_mixed_rows_are_refused() -> None:
    a = evaluate_chunk("RCC-3R-Reach-v0", "rcc", "reckless", 0, 1)
    b = evaluate_chunk("RCC-3R-Reach-v0", "rcc", "reckless", 2, 1)
    with pytest.raises(InvalidConfigError, match="episode 1 is missing"):
        combine_chunks([a, b])
    with pytest.raises(InvalidConfigError, match="without gaps"):
        combine_chunks([a, a])
    with pytest.raises(InvalidConfigError, match="one \\(env, filter, agent\\)"):
        combine_chunks([a, dataclasses.replace(b, filter="none", first=1)])
    with pytest.raises(InvalidConfigError, match="none"):
        combine_chunks([])


@pytest.mark.parametrize(("first", "count", "name"), [(-1, 1, "first"), (0, 0, "episodes"), (True, 1, "first")])
def test_bad_chunk_bounds_are_named(first, count, name) -> None:
    with pytest.raises(InvalidConfigError, match=name):
        evaluate_chunk("RCC-3R-Reach-v0", "rcc", "reckless", first, count)
