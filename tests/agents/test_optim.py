"""FusedAdam against its reference, torch.optim.Adam(fused=True): the same bits, step by step."""

from __future__ import annotations

import copy
from collections.abc import Callable

import pytest
import torch
from torch import nn

from prsa_cli.agents.optim import FusedAdam, adam


def _nets(seed: int = 0) -> tuple[nn.Sequential, nn.Sequential]:
    torch.manual_seed(seed)
    net = nn.Sequential(nn.Linear(5, 7), nn.ReLU(), nn.Linear(7, 2))
    return net, copy.deepcopy(net)


def _groups(net: nn.Sequential, weight_decay: float = 0.0) -> list[dict[str, object]]:
    """Two groups with their own learning rates, as the SAC actor and temperature have."""
    first, second = net[0], net[2]
    return [
        {"params": list(first.parameters()), "lr": 1e-3, "weight_decay": weight_decay},
        {"params": list(second.parameters()), "lr": 3e-4, "weight_decay": weight_decay},
    ]


def _loss_step(
    net: nn.Sequential, opt: torch.optim.Optimizer, x: torch.Tensor, skip_last: bool = False
) -> None:
    opt.zero_grad(set_to_none=True)
    net(x).pow(2).mean().backward()
    if skip_last:  # a parameter without a gradient this step: Adam leaves it and its state alone
        net[2].bias.grad = None
    opt.step()


def _assert_same(
    a: nn.Module, b: nn.Module, opt_a: torch.optim.Optimizer, opt_b: torch.optim.Optimizer
) -> None:
    for p, q in zip(a.parameters(), b.parameters(), strict=True):
        assert torch.equal(p, q)
        sa, sb = opt_a.state[p], opt_b.state[q]
        assert sa.keys() == sb.keys()
        for key in sa:
            assert torch.equal(sa[key], sb[key]), key


def _count_adam_steps(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """How often FusedAdam hands a step to Adam.step (the long path)."""
    calls = [0]
    original: Callable[..., object] = FusedAdam._adam_step

    def counting(self: FusedAdam, closure: object) -> object:
        calls[0] += 1
        return original(self, closure)

    monkeypatch.setattr(FusedAdam, "_adam_step", counting)
    return calls


@pytest.mark.parametrize("weight_decay", [0.0, 0.01])
def test_fused_adam_steps_are_bit_identical_to_torch_adam(
    monkeypatch: pytest.MonkeyPatch, weight_decay: float
) -> None:
    calls = _count_adam_steps(monkeypatch)
    a, b = _nets()
    ref = torch.optim.Adam(_groups(a, weight_decay), fused=True)
    ours = FusedAdam(_groups(b, weight_decay))
    gen = torch.Generator().manual_seed(1)
    for i in range(60):
        x = torch.randn(16, 5, generator=gen) * (1e3 if i == 30 else 1.0)  # one large gradient
        _loss_step(a, ref, x, skip_last=i % 17 == 5)
        _loss_step(b, ours, x, skip_last=i % 17 == 5)
        _assert_same(a, b, ref, ours)
    # the short path did the work: Adam.step ran for the first step (it creates the state) and
    # for the steps where one parameter had no gradient, and for nothing else
    assert calls[0] == 1 + sum(1 for i in range(60) if i % 17 == 5)


def test_fused_adam_state_dict_is_adams_in_both_directions() -> None:
    a, b = _nets()
    ref = torch.optim.Adam(_groups(a), fused=True)
    ours = FusedAdam(_groups(b))
    x = torch.randn(8, 5, generator=torch.Generator().manual_seed(2))
    for _ in range(5):
        _loss_step(a, ref, x)
        _loss_step(b, ours, x)
    # swap: each continues from the other's state dict
    a2, b2 = copy.deepcopy(a), copy.deepcopy(b)
    ref2 = torch.optim.Adam(_groups(a2), fused=True)
    ours2 = FusedAdam(_groups(b2))
    ref2.load_state_dict(ours.state_dict())
    ours2.load_state_dict(ref.state_dict())
    for _ in range(5):
        _loss_step(a2, ref2, x)
        _loss_step(b2, ours2, x)
    _assert_same(a2, b2, ref2, ours2)


def test_fused_adam_runs_step_hooks() -> None:
    a, b = _nets()
    ref = torch.optim.Adam(_groups(a), fused=True)
    ours = FusedAdam(_groups(b))
    seen: list[str] = []
    ours.register_step_pre_hook(lambda opt, args, kwargs: seen.append("pre"))
    ours.register_step_post_hook(lambda opt, args, kwargs: seen.append("post"))
    x = torch.randn(8, 5, generator=torch.Generator().manual_seed(3))
    for _ in range(3):
        _loss_step(a, ref, x)
        _loss_step(b, ours, x)
    assert seen == ["pre", "post"] * 3
    _assert_same(a, b, ref, ours)


def test_a_deep_copy_of_fused_adam_steps_as_the_original() -> None:
    """Optimizer pickles only its defaults, state and groups: the copy rebuilds the rest."""
    _, net = _nets()
    ours = FusedAdam(_groups(net))
    x = torch.randn(8, 5, generator=torch.Generator().manual_seed(4))
    for _ in range(3):
        _loss_step(net, ours, x)
    net(x).pow(2).mean().backward()
    clone = copy.deepcopy(ours)  # its own copies of the parameters and state
    originals = [p for g in ours.param_groups for p in g["params"]]
    copies = [p for g in clone.param_groups for p in g["params"]]
    for p, q in zip(originals, copies, strict=True):
        assert p.grad is not None
        q.grad = p.grad.clone()  # a Parameter's deep copy leaves its gradient behind
    ours.step()
    clone.step()
    assert all(torch.equal(p, q) for p, q in zip(originals, copies, strict=True))


def test_adam_factory_gives_one_fused_adam_with_a_learning_rate_per_group() -> None:
    net, _ = _nets()
    opt = adam([(net[0].parameters(), 1e-3), (net[2].parameters(), 3e-4)])
    assert isinstance(opt, FusedAdam) and opt.defaults["fused"] is True
    assert [g["lr"] for g in opt.param_groups] == [1e-3, 3e-4]
