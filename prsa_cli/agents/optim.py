"""The agents' optimizer: torch's Adam (Kingma & Ba 2015) with its fused kernel."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import torch
from torch import Tensor, nn


def adam(groups: Iterable[tuple[Iterable[nn.Parameter], float]]) -> torch.optim.Adam:
    """One Adam over several parameter groups, each with its own learning rate.

    ``fused=True``: torch runs each step as one kernel call over all the tensors of a group
    instead of a chain of element-wise ops per tensor, which on these small networks is a
    measurable part of an update (``docs/agents.md``). The arithmetic is Adam's own.
    """
    return torch.optim.Adam([{"params": list(params), "lr": lr} for params, lr in groups], fused=True)


def load_adam_state(opt: torch.optim.Adam, state: dict[str, Any]) -> None:
    """``opt.load_state_dict(state)``, with each moment in the shape of its parameter.

    Checkpoints written before the CLN's members were stacked (``EnsembleConv1d``) hold that
    layer's moments in the shape of one grouped convolution's weight: the same numbers in the
    same order. Adam is element-wise, so only the shape is wrong; a size that differs is an
    error (``RuntimeError``), as in ``load_state_dict``.
    """
    opt.load_state_dict(state)
    for group in opt.param_groups:
        for p in group["params"]:
            moments = opt.state[p]
            for key, value in list(moments.items()):
                if isinstance(value, Tensor) and value.dim() > 0 and value.shape != p.shape:
                    moments[key] = value.view(p.shape)
