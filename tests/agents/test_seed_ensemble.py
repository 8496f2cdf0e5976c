"""``SeedEnsemble``: S seeds of SAC / IRSAC updated as one batched ensemble.

Checked here, at the default configs (batch 128, 128×2; IRSAC's ICM on 32 of the rows):

* per-member determinism: member k of an S-member ensemble (S = 2, 3, 5, in any position,
  with any other seeds beside it) ends bit for bit where an ensemble of that seed alone
  (S = 1) ends, after 50 updates, and acts as it does;
* a member resumed alone from its stored ``SAC`` state continues bit for bit;
* against S separate ``SAC`` agents (the peer): the same update to float32 rounding;
* the same seeds twice give the same bits; a member fed another seed's data is caught.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch

from prsa_cli.agents.buffer import ReplayBatch
from prsa_cli.agents.config import IRSACConfig, SACConfig
from prsa_cli.agents.sac import SAC
from prsa_cli.agents.seed_ensemble import SeedEnsemble
from prsa_cli.errors import TrainingError

OBS, ACT, N_UPDATES = 44, 2, 50
CONFIGS: dict[str, SACConfig | IRSACConfig] = {"sac": SACConfig(), "irsac": IRSACConfig()}
GROUPS = {2: [3, 1], 3: [0, 4, 2], 5: [4, 2, 0, 3, 1]}  # seeds in shuffled positions


@pytest.fixture(autouse=True)
def _one_thread() -> Any:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the config's default (threads is part of the determinism key)
    yield
    torch.set_num_threads(threads)


def agent(config: SACConfig | IRSACConfig, seed: int) -> SAC:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(1000 + seed)
        return SAC(config, OBS, ACT, seed)


def batches(seed: int, n: int, B: int) -> list[ReplayBatch]:
    """Seed ``seed``'s own replay batches: they depend on the seed alone."""
    rng = np.random.default_rng(seed)

    def t(*shape: int) -> torch.Tensor:
        return torch.from_numpy(rng.random(shape, dtype=np.float32))

    return [
        ReplayBatch(
            t(B, OBS),
            t(B, ACT) * 2 - 1,
            t(B) - 0.5,
            t(B, OBS),
            (t(B) < 0.05).float(),
            torch.full((B,), 0.99),
            torch.ones(B),
            torch.zeros(B),
        )
        for _ in range(n)
    ]


def state(a: SAC) -> dict[str, torch.Tensor]:
    """Every parameter and Adam moment of ``a``, flat."""
    out = {
        f"{m}.{k}": v.detach().clone() for m, mod in a.modules.items() for k, v in mod.state_dict().items()
    }
    out["log_alpha"] = a.log_alpha.detach().clone()
    for name in ("actor_opt", "critic_opt", "icm_opt"):
        opt = getattr(a, name)
        for i, p in enumerate(q for g in ([] if opt is None else opt.param_groups) for q in g["params"]):
            for key, value in opt.state[p].items():
                out[f"{name}.{i}.{key}"] = value.clone()
    return out


def train(config: SACConfig | IRSACConfig, seeds: list[int], n: int, data_of: Any = None) -> dict[int, SAC]:
    """``n`` updates of an ensemble of ``seeds``; each member stored back into a ``SAC``."""
    agents = [agent(config, s) for s in seeds]
    ens = SeedEnsemble.from_agents(agents, seeds)
    data = [batches(s if data_of is None else data_of(s), n, config.batch_size) for s in seeds]
    for i in range(n):
        ens.update([d[i] for d in data], i)
    ens.store(agents)
    return dict(zip(seeds, agents, strict=True))


def max_diff(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> float:
    assert a.keys() == b.keys()
    return max(float((a[k].float() - b[k].float()).abs().max()) for k in a)


@pytest.fixture(scope="module")
def alone() -> dict[str, dict[int, dict[str, torch.Tensor]]]:
    """Each seed 0-4 trained as an ensemble of itself alone (S = 1), per agent kind."""
    torch.set_num_threads(1)
    return {kind: {s: state(train(c, [s], N_UPDATES)[s]) for s in range(5)} for kind, c in CONFIGS.items()}


@pytest.mark.parametrize("kind", ["sac", "irsac"])
@pytest.mark.parametrize("S", [2, 3, 5])
def test_a_member_ends_bit_for_bit_where_its_seed_alone_ends(kind: str, S: int, alone: Any) -> None:
    trained = train(CONFIGS[kind], GROUPS[S], N_UPDATES)
    for seed, a in trained.items():
        mine, theirs = state(a), alone[kind][seed]
        assert mine.keys() == theirs.keys()
        differing = [k for k in mine if not torch.equal(mine[k], theirs[k])]
        assert differing == [], (
            f"seed {seed} in {GROUPS[S]}: {differing[:5]}, max {max_diff(mine, theirs):.2e}"
        )


def test_the_check_sees_a_member_trained_on_another_seeds_data(alone: Any) -> None:
    # seed 1 given seed 2's batches: the comparison above must then fail
    trained = train(CONFIGS["sac"], [0, 1], N_UPDATES, data_of=lambda s: 2 if s == 1 else s)
    assert max_diff(state(trained[0]), alone["sac"][0]) == 0.0
    assert max_diff(state(trained[1]), alone["sac"][1]) > 1e-3


@pytest.mark.parametrize("kind", ["sac", "irsac"])
def test_a_member_resumed_alone_continues_bit_for_bit(kind: str) -> None:
    c, seeds, n = CONFIGS[kind], [0, 1, 2], 10
    straight = train(c, seeds, 2 * n)
    first = train(c, seeds, n)  # then member 1 goes on alone from its stored SAC state
    ens = SeedEnsemble.from_agents([first[1]], [1])
    for i, b in enumerate(batches(1, 2 * n, c.batch_size)[n:]):
        ens.update([b], n + i)
    resumed = agent(c, 1)
    ens.store([resumed])
    assert max_diff(state(resumed), state(straight[1])) == 0.0
    assert torch.equal(resumed.generator.get_state(), straight[1].generator.get_state())


def test_store_then_from_agents_round_trips_every_weight_moment_and_generator() -> None:
    c = CONFIGS["irsac"]
    trained = train(c, [0, 1], 3)
    agents = [trained[0], trained[1]]
    copies = [agent(c, 7), agent(c, 8)]
    SeedEnsemble.from_agents(agents).store(copies)
    for a, b in zip(agents, copies, strict=True):
        assert max_diff(state(a), state(b)) == 0.0
        assert torch.equal(a.generator.get_state(), b.generator.get_state())


def test_acting_draws_each_members_noise_from_its_own_generator() -> None:
    c = CONFIGS["sac"]
    obs = np.random.default_rng(0).random((3, OBS), dtype=np.float32)
    # each member's first three actions equal its own alone (its generator advances alike)
    group = SeedEnsemble.from_agents([agent(c, s) for s in (5, 6, 7)])
    singles = [SeedEnsemble.from_agents([agent(c, s)]) for s in (5, 6, 7)]
    for _ in range(3):
        acts = group.act(obs)
        for k, single in enumerate(singles):
            assert np.array_equal(single.act(obs[k : k + 1])[0], acts[k])
    assert np.array_equal(
        group.act(obs, deterministic=True)[1], singles[1].act(obs[1:2], deterministic=True)[0]
    )


def relative_difference(a: SAC, b: SAC, start: SAC) -> float:
    """‖θ_a - θ_b‖ / ‖θ_b - θ_start‖ over every parameter: how far apart two runs of the same
    updates end, against how far the updates moved the weights."""
    pa, pb, p0 = (
        torch.cat([p.detach().flatten() for m in x.modules.values() for p in m.parameters()])
        for x in (a, b, start)
    )
    return float((pa - pb).norm() / (pb - p0).norm())


@pytest.fixture
def float64() -> Any:
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(torch.float32)


def peer_and_ensemble(kind: str, seed: int, n: int, dtype: torch.dtype) -> tuple[SAC, SAC, SAC]:
    """(member ``seed`` of an ensemble of [0, 1, 2], the seed's own SAC on the same batches
    and noise, the initial agent) after ``n`` updates, in ``dtype``."""
    c = CONFIGS[kind]
    data = {
        s: [ReplayBatch(*(x.to(dtype) for x in b[:8])) for b in batches(s, n, c.batch_size)]
        for s in (0, 1, 2)
    }
    agents = [agent(c, s) for s in (0, 1, 2)]
    ens = SeedEnsemble.from_agents(agents)
    for i in range(n):
        ens.update([data[s][i] for s in (0, 1, 2)], i)
    ens.store(agents)
    peer = agent(c, seed)
    for i, b in enumerate(data[seed]):
        peer.update(b, i)
    return agents[seed], peer, agent(c, seed)


@pytest.mark.parametrize("kind", ["sac", "irsac"])
def test_against_separate_sac_agents_in_float64_the_update_is_the_same(kind: str, float64: None) -> None:
    # The peer: each seed's own SAC.update on the same batches and the same noise (SAC draws
    # it from the same generator in the same order). In float64 the two agree to 1e-14 of
    # the weights' movement after 50 updates: the same arithmetic, summed in other orders.
    for seed in (0, 2):
        rel = relative_difference(*peer_and_ensemble(kind, seed, N_UPDATES, torch.float64))
        assert rel < 1e-12


@pytest.mark.parametrize("kind", ["sac", "irsac"])
def test_against_separate_sac_agents_in_float32_the_difference_is_rounding(kind: str) -> None:
    # In float32 they are not bit-exact: SAC's actor and ICM run nn.Linear (addmm), the
    # ensemble baddbmm, whose sums round differently (the first update: a few ulps, up to
    # 1.7e-6 on IRSAC's ICM). Adam divides each gradient by its own running magnitude, so a
    # rounding-level difference in a gradient near zero moves that weight by up to
    # lr = 1e-3, and rounding grows: measured ‖Δθ‖/‖θ - θ_0‖ after 10 updates up to
    # 1.6e-3 (IRSAC, seeds 0-2), after 50 updates 5e-7 (SAC) and 4.9e-2 (IRSAC; max |Δ| 1.6e-2). So the
    # bound is checked after 10 updates, where rounding is still far below a bug's effect
    # (a member trained on another seed's batches: above 0.1, the test below).
    for seed in (0, 1, 2):
        a, peer, start = peer_and_ensemble(kind, seed, 10, torch.float32)
        assert relative_difference(a, peer, start) < 1e-2


def test_the_relative_difference_sees_another_seeds_data() -> None:
    c = CONFIGS["sac"]
    wrong = train(c, [0, 1], N_UPDATES, data_of=lambda s: 2 if s == 1 else s)
    peer = agent(c, 1)
    for i, b in enumerate(batches(1, N_UPDATES, c.batch_size)):
        peer.update(b, i)
    assert relative_difference(wrong[1], peer, agent(c, 1)) > 0.1


def test_the_same_seeds_give_the_same_bits_twice() -> None:
    c = CONFIGS["irsac"]
    first, second = train(c, [0, 1, 2], 20), train(c, [0, 1, 2], 20)
    for s in first:
        assert max_diff(state(first[s]), state(second[s])) == 0.0


def test_a_non_finite_loss_names_the_member_and_its_seed() -> None:
    c = CONFIGS["sac"]
    ens = SeedEnsemble.from_agents([agent(c, s) for s in (4, 9)], [4, 9])
    good, bad = batches(4, 1, c.batch_size)[0], batches(9, 1, c.batch_size)[0]
    bad = bad._replace(rewards=torch.full_like(bad.rewards, float("nan")))
    with pytest.raises(TrainingError, match=r"losses/qf.*member 1 \(seed 9\).*gradient update 7"):
        ens.update([good, bad], 7)
