"""The filter defaults of each env id: written once (the registry), quoted by the docs from it."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

import rcc_gym  # noqa: F401
from benchmarks.task_quality import defaults_table
from rcc_gym.envs.registration import DEFAULT_FILTER_OPTIONS, IMPROVED_FILTER_OPTIONS, PAPER_FILTER_OPTIONS

DOC = Path(__file__).resolve().parents[2] / "docs" / "task_quality.md"


def test_docs_quote_the_registry() -> None:
    assert defaults_table() in DOC.read_text()


def test_each_id_gets_the_paper_options_then_ours() -> None:
    for robot, env_id in (("3r", "RCC-3R-Reach-v0"), ("7r", "RCC-7R-Reach-v0"), ("7r_wall", "RCC-7R-Wall-v0")):
        assert DEFAULT_FILTER_OPTIONS[robot] == PAPER_FILTER_OPTIONS[robot] | IMPROVED_FILTER_OPTIONS[robot]
        flt = gym.make(env_id).get_wrapper_attr("maker").filter
        for key, value in DEFAULT_FILTER_OPTIONS[robot].items():
            assert getattr(flt, key) == value, (env_id, key)
