"""The agents' Adam against Adam as Kingma & Ba write it (Algorithm 1), in float64 numpy."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from prsa_cli.agents.optim import adam

BETA1, BETA2, EPS = 0.9, 0.999, 1e-8  # torch's defaults, which the agents use


def _adam_np(
    theta: np.ndarray, grads: list[np.ndarray], lr: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """θ after one Adam step per gradient, and the moments m, v: Kingma & Ba, Algorithm 1
    (eps outside the square root, added to the bias-corrected √v̂, as torch does)."""
    m, v = np.zeros_like(theta), np.zeros_like(theta)
    for t, g in enumerate(grads, start=1):
        m = BETA1 * m + (1 - BETA1) * g
        v = BETA2 * v + (1 - BETA2) * g * g
        m_hat, v_hat = m / (1 - BETA1**t), v / (1 - BETA2**t)
        theta = theta - lr * m_hat / (np.sqrt(v_hat) + EPS)
    return theta, m, v


def test_adam_steps_each_group_with_its_own_learning_rate_as_the_paper_writes_adam() -> None:
    torch.manual_seed(0)
    first, second = nn.Linear(4, 3), nn.Linear(3, 2)
    start = [p.detach().double().numpy().copy() for p in (*first.parameters(), *second.parameters())]
    opt = adam([(first.parameters(), 1e-2), (second.parameters(), 3e-3)])
    gen = torch.Generator().manual_seed(1)
    grads: list[list[np.ndarray]] = [[] for _ in start]
    for _ in range(20):
        opt.zero_grad(set_to_none=True)
        x = torch.randn(8, 4, generator=gen)
        second(torch.relu(first(x))).pow(2).mean().backward()
        params = [*first.parameters(), *second.parameters()]
        for k, p in enumerate(params):
            assert p.grad is not None
            grads[k].append(p.grad.double().numpy().copy())
        opt.step()
    # each step's update is a few lr in size, and float32 rounds θ at each of the 20 steps
    lrs = [1e-2, 1e-2, 3e-3, 3e-3]
    for p, theta0, g, lr in zip(params, start, grads, lrs, strict=True):
        theta, m, v = _adam_np(theta0, g, lr)
        np.testing.assert_allclose(p.detach().double().numpy(), theta, rtol=0, atol=1e-6)
        state = opt.state[p]
        np.testing.assert_allclose(state["exp_avg"].double().numpy(), m, rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(state["exp_avg_sq"].double().numpy(), v, rtol=1e-5, atol=1e-12)
        assert float(state["step"]) == 20


def test_adam_is_torchs_fused_adam_with_a_learning_rate_per_group() -> None:
    net = nn.Sequential(nn.Linear(5, 7), nn.ReLU(), nn.Linear(7, 2))
    opt = adam([(net[0].parameters(), 1e-3), (net[2].parameters(), 3e-4)])
    assert type(opt) is torch.optim.Adam and opt.defaults["fused"] is True
    assert [g["lr"] for g in opt.param_groups] == [1e-3, 3e-4]
