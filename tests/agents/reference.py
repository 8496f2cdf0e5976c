"""Independent float64 numpy re-implementations of the networks, for hand-checked tests."""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from prsa_cli.agents.networks import EnsembleCritic


def np_params(module: nn.Module) -> dict[str, np.ndarray]:
    return {k: v.detach().double().numpy().copy() for k, v in module.state_dict().items()}


def relu(x: np.ndarray) -> np.ndarray:
    out: np.ndarray = np.maximum(x, 0.0)
    return out


def layer_norm_np(x: np.ndarray, eps: float = 1e-5) -> np.ndarray:
    """LayerNorm without affine over the last axis (biased variance, as torch)."""
    out: np.ndarray = (x - x.mean(-1, keepdims=True)) / np.sqrt(x.var(-1, keepdims=True) + eps)
    return out


def mlp_np(
    p: dict[str, np.ndarray], prefix: str, x: np.ndarray, n_linear: int, layer_norm: bool = False
) -> np.ndarray:
    """nn.Sequential of Linear/ReLU: linear layers sit at indices 0, 2, 4, ...
    (0, 3, 6, ... with a LayerNorm between each hidden Linear and its ReLU)."""
    step = 3 if layer_norm else 2
    for i in range(n_linear):
        x = x @ p[f"{prefix}{step * i}.weight"].T + p[f"{prefix}{step * i}.bias"]
        if i < n_linear - 1:
            x = relu(layer_norm_np(x) if layer_norm else x)
    return x


def critic_np(
    p: dict[str, np.ndarray], obs: np.ndarray, act: np.ndarray, n_layers: int, layer_norm: bool = False
) -> np.ndarray:
    """EnsembleCritic without encoder, member by member: returns (n, B)."""
    x0 = np.concatenate([obs, act], axis=1)
    out = []
    for k in range(p["layers.0.weight"].shape[0]):
        x = x0
        for i in range(n_layers):
            x = x @ p[f"layers.{i}.weight"][k] + p[f"layers.{i}.bias"][k]
            if i < n_layers - 1:
                x = relu(layer_norm_np(x) if layer_norm else x)
        out.append(x[:, 0])
    return np.stack(out)


def n_layers(critic: EnsembleCritic) -> int:
    return len(critic.layers)


def gauss_logpdf(u: np.ndarray, mean: np.ndarray, log_std: np.ndarray) -> np.ndarray:
    std = np.exp(log_std)
    logp: np.ndarray = -0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * math.log(2 * math.pi)
    return logp


def squashed_logp_naive(
    mean: np.ndarray, log_std: np.ndarray, eps: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """a = tanh(u), log π(a) = Σ log N(u) - log(1 - tanh(u)²), textbook form in float64."""
    u = mean + np.exp(log_std) * eps
    a = np.tanh(u)
    return a, (gauss_logpdf(u, mean, log_std) - np.log(1.0 - np.tanh(u) ** 2)).sum(axis=1)


def t64(x: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, dtype=np.float32))
