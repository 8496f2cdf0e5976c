"""The agents' optimizer: Adam with torch's fused kernel, stepped with less Python around it."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import torch
from torch import Tensor, nn
from torch.optim.optimizer import _global_optimizer_post_hooks, _global_optimizer_pre_hooks


class FusedAdam(torch.optim.Adam):
    """``torch.optim.Adam(fused=True)`` whose :meth:`step` calls the fused kernel itself.

    Why: on these small networks the Python layers of ``Adam.step`` around its one kernel
    call (the profiling and grad-mode wrappers, the state bookkeeping, regrouping the tensors
    by device and dtype), with ``zero_grad``'s profiler label, cost about 9 % of a whole SAC
    update (``benchmarks/adam_step.py``; docs/agents.md, "Adam's step without its Python
    layers"). :meth:`step` makes the two calls that
    ``torch.optim.adam._fused_adam`` makes (``torch._foreach_add_`` on the step counters, then
    ``torch._fused_adam_``) on the same tensors in the same order, so parameters and optimizer
    state come out the same to the bit (``tests/agents/test_optim.py``), and the state dict is
    Adam's own. Whatever that short path does not cover goes through ``Adam.step``: the
    first step (which creates the state), a parameter without a gradient, a closure, step
    hooks, and options these agents never set (amsgrad, maximize, capturable, differentiable,
    tensor learning rates, complex or mixed-dtype parameters).

    ``torch._fused_adam_`` is a private op of torch (pinned in ``pyproject.toml``); the
    bit-for-bit comparison with ``Adam.step`` in the tests is what catches a change of it.
    """

    def __init__(self, params: Iterable[dict[str, Any]]) -> None:
        super().__init__(params, fused=True)

    def _one_kind(self) -> bool:
        """All parameters real, on one device, of one dtype: one kernel call per group."""
        tensors = [p for group in self.param_groups for p in group["params"]]
        first = tensors[0]
        return all(
            p.device == first.device and p.dtype == first.dtype and not p.is_complex() for p in tensors
        )

    def _short_path_applies(self) -> bool:
        one_kind = self.__dict__.get("_params_of_one_kind")  # not in Optimizer's pickled state
        if one_kind is None:
            one_kind = self.__dict__["_params_of_one_kind"] = self._one_kind()
        if not one_kind or _global_optimizer_pre_hooks or _global_optimizer_post_hooks:
            return False
        if self._optimizer_step_pre_hooks or self._optimizer_step_post_hooks:
            return False
        for group in self.param_groups:
            if (
                group["amsgrad"]
                or group["maximize"]
                or group["capturable"]
                or group["differentiable"]
                or group.get("decoupled_weight_decay", False)
                or isinstance(group["lr"], Tensor)
                or any(isinstance(beta, Tensor) for beta in group["betas"])
            ):
                return False
            for p in group["params"]:
                if p.grad is None or p.grad.is_sparse or "step" not in self.state[p]:
                    return False
        return True

    def _adam_step(self, closure: Callable[[], float] | None) -> float | None:
        """``Adam.step`` as torch runs it, with the step hooks and the profiler label."""
        adam_step = torch.optim.Adam.step
        if not getattr(adam_step, "hooked", False):
            adam_step = self.profile_hook_step(adam_step)
        loss: float | None = adam_step(self, closure)
        return loss

    def zero_grad(self, set_to_none: bool = True) -> None:
        """``Optimizer.zero_grad`` without its profiler label (part of the cost measured above)."""
        if not set_to_none:
            super().zero_grad(set_to_none=False)
            return
        for group in self.param_groups:
            for p in group["params"]:
                p.grad = None

    @torch.no_grad()
    def step(self, closure: Callable[[], float] | None = None) -> float | None:  # type: ignore[override]
        if closure is not None or not self._short_path_applies():
            return self._adam_step(closure)
        for group in self.param_groups:
            params: list[Tensor] = group["params"]
            states = [self.state[p] for p in params]
            steps: list[Tensor] = [s["step"] for s in states]
            beta1, beta2 = group["betas"]
            torch._foreach_add_(steps, 1)
            torch._fused_adam_(
                params,
                [p.grad for p in params],  # type: ignore[misc]  # not None: checked above
                [s["exp_avg"] for s in states],
                [s["exp_avg_sq"] for s in states],
                [],
                steps,
                lr=group["lr"],
                beta1=beta1,
                beta2=beta2,
                weight_decay=group["weight_decay"],
                eps=group["eps"],
                amsgrad=False,
                maximize=False,
                grad_scale=None,
                found_inf=None,
            )
        return None


# Optimizer.__init__ wraps a class's ``step`` in its hook-and-profiler wrapper unless the step is
# marked ``hooked``; the short path checks for hooks itself and runs the wrapper when they exist.
FusedAdam.step.hooked = True  # type: ignore[attr-defined]


def adam(groups: Iterable[tuple[Iterable[nn.Parameter], float]]) -> FusedAdam:
    """One fused Adam over several parameter groups (each with its own learning rate)."""
    return FusedAdam([{"params": list(params), "lr": lr} for params, lr in groups])
