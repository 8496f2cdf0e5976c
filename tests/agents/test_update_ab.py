"""The side-by-side update harness of the benchmarks: its bit check and its round order."""

from __future__ import annotations

import copy
from typing import Any

import torch

from prsa_cli.agents.buffer import add_random_transitions
from prsa_cli.agents.config import SACConfig
from prsa_cli.agents.sac import SAC
from prsa_cli.bench.update_ab import Comparison, compare_updates, same_parameters


def _tiny_sac() -> SAC:
    return SAC(SACConfig(actor_hidden=(8,), critic_hidden=(8,), batch_size=16), 5, 2, seed=0)


def test_same_parameters_sees_one_changed_weight() -> None:
    a = _tiny_sac()
    b = copy.deepcopy(a)
    assert same_parameters(a, b)
    with torch.no_grad():
        next(b.critic.parameters()).view(-1)[0] += 1e-7
    assert not same_parameters(a, b)


def test_equal_copies_train_the_same_bits_and_get_one_time_per_round() -> None:
    a = _tiny_sac()
    b = copy.deepcopy(a)
    buffers = [add_random_transitions(agent.make_buffer(100, 0), 50) for agent in (a, b)]
    result = compare_updates([a, b], buffers, check=5, rounds=3, updates=2)
    assert result.same and [len(t) for t in result.ms] == [3, 3]
    # a different seed for the second copy's policy noise: the check must notice
    c = _tiny_sac()
    d = copy.deepcopy(c)
    d.generator.manual_seed(1)
    buffers = [add_random_transitions(agent.make_buffer(100, 0), 50) for agent in (c, d)]
    assert not compare_updates([c, d], buffers, check=5, rounds=1, updates=1).same


class _Recorder:
    """Stands in for an agent: records which update indices it was asked to learn from."""

    def __init__(self, name: str, log: list[tuple[str, int]]) -> None:
        self.name, self.log = name, log
        self.modules: dict[str, Any] = {}

    def learn(self, buffer: object, update_index: int) -> dict[str, Any]:
        self.log.append((self.name, update_index))
        return {}


def test_rounds_alternate_which_version_goes_first() -> None:
    log: list[tuple[str, int]] = []
    agents: Any = [_Recorder("a", log), _Recorder("b", log)]
    compare_updates(agents, [None, None], check=1, rounds=2, updates=1)  # type: ignore[list-item]
    assert log == [("a", 0), ("b", 0), ("a", 1), ("b", 1), ("b", 2), ("a", 2)]


def test_median_round_ratio_is_second_over_first() -> None:
    assert Comparison(True, ([2.0, 4.0, 1.0], [1.0, 4.0, 2.0])).median_round_ratio == 1.0
    assert Comparison(True, ([2.0], [3.0])).median_round_ratio == 1.5


def test_each_round_is_timed_on_the_given_clock() -> None:
    ticks = iter(range(100))
    agents: Any = [_Recorder("a", []), _Recorder("b", [])]
    buffers: Any = [None, None]
    result = compare_updates(agents, buffers, check=0, rounds=2, updates=4, clock=lambda: float(next(ticks)))
    assert result.ms == ([250.0, 250.0], [250.0, 250.0])  # one tick per round of 4 updates, in ms per update
