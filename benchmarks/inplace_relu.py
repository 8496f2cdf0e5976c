"""The in-place ReLUs of ``prsa_cli.agents.networks``, measured against the out-of-place ReLUs
they replaced: the same agent's update, side by side in one process.

    python benchmarks/inplace_relu.py [--agent sac] [--hidden 256] [--batch 256] [--threads 2]
                                      [--rounds 16] [--updates 150] [--check 300]

The baseline is the same code with every ``F.relu(x, inplace=True)`` of the networks run as
``F.relu(x)``: the script swaps the module's ``F`` for a namespace whose ``relu`` ignores
``inplace`` while the baseline agent learns. It checks that both train the same parameters to
the bit over ``--check`` updates, then times them in alternating rounds (wall time, so that
``--threads 2`` is timed as a user waits for it; denormals flushed as in training) and prints
the medians and the median of the per-round ratios. The defaults are ``prsa bench train``'s
256×2, batch 256 setup, on two threads.
"""

from __future__ import annotations

import argparse
import copy
import time
import types
from typing import Any

import torch
import torch.nn.functional as F  # noqa: N812 (the usual alias)

from prsa_cli.agents import networks
from prsa_cli.agents.buffer import add_random_transitions
from prsa_cli.agents.config import config_from_dict
from prsa_cli.agents.factory import build_agent
from prsa_cli.bench.update_ab import compare_updates, report


def _out_of_place_relu(x: torch.Tensor, inplace: bool = False) -> torch.Tensor:
    return F.relu(x)


class _OutOfPlaceF(types.ModuleType):
    """``torch.nn.functional``, except that ``relu`` always returns a new tensor."""

    relu = staticmethod(_out_of_place_relu)

    def __getattr__(self, name: str) -> Any:
        return getattr(F, name)


class _WithFunctional:
    """An agent that learns with ``functional`` as the networks' ``F`` (and restores it after)."""

    def __init__(self, agent: Any, functional: Any) -> None:
        self.agent, self.functional = agent, functional
        self.modules = agent.modules

    def learn(self, buffer: Any, update_index: int) -> dict[str, torch.Tensor]:
        saved = getattr(networks, "F")  # noqa: B009 (not re-exported: mypy wants getattr)
        setattr(networks, "F", self.functional)  # noqa: B010
        try:
            out: dict[str, torch.Tensor] = self.agent.learn(buffer, update_index)
            return out
        finally:
            setattr(networks, "F", saved)  # noqa: B010


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--agent", choices=["sac", "irsac", "td3"], default="sac")
    parser.add_argument("--hidden", type=int, default=256)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=16)
    parser.add_argument("--updates", type=int, default=150)
    parser.add_argument("--check", type=int, default=300)
    args = parser.parse_args()
    probe = torch.ones(3)
    assert _OutOfPlaceF("F").relu(probe, inplace=True) is not probe  # the baseline really is out of place
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    h = (args.hidden, args.hidden)
    config = config_from_dict(
        {"kind": args.agent, "actor_hidden": h, "critic_hidden": h, "batch_size": args.batch}
    )
    obs_dim, act_dim = 42, 2
    in_place = build_agent(config, obs_dim, act_dim, 0)
    out_of_place = copy.deepcopy(in_place)
    agents = [_WithFunctional(out_of_place, _OutOfPlaceF("F")), _WithFunctional(in_place, F)]
    buffers = [add_random_transitions(a.agent.make_buffer(100_000, 0), 20_000) for a in agents]
    result = compare_updates(
        agents,
        buffers,
        args.check,
        args.rounds,
        args.updates,
        clock=time.perf_counter,
    )
    print(
        f"{args.agent} {args.hidden}x2, batch {args.batch}, {args.threads} thread(s): parameters after "
        f"{args.check} updates {'bit-identical' if result.same else 'differ'}"
    )
    report(result, ("out of place", "in place"))


if __name__ == "__main__":
    main()
