"""ITD3-CLN update rate with the CLN encoder run as one grouped convolution vs member by
member (what ``prsa_cli.agents.networks.CLNEncoder`` does), in alternating rounds inside
one process so that load hits both alike. Both compute the same network.

    python benchmarks/cln_grouped_vs_members.py [--rounds 6] [--updates 30]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor

from prsa_cli.agents import networks
from prsa_cli.agents.buffer import random_batch
from prsa_cli.agents.config import TD3Config
from prsa_cli.agents.td3 import TD3

OBS_DIM, ACT_DIM, BATCH = 194, 2, 256  # the raw 190-beam scan + goal (fig10/itd3-cln)


def grouped_forward(self: networks.CLNEncoder, obs: Tensor, members: int | None = None) -> Tensor:
    """The earlier forward: all members in one ``conv1d(groups=n)``."""
    n, B = members or self.n, obs.shape[0]
    x = obs[:, self.lo : self.hi].unsqueeze(1).expand(B, self.n, self.hi - self.lo)
    for conv in self.convs:
        assert isinstance(conv, torch.nn.Conv1d)
        x = F.relu(F.conv1d(x, conv.weight, conv.bias, conv.stride, groups=self.n))
    feats = x.reshape(B, self.n, -1).transpose(0, 1)[:n]
    rest = torch.cat([obs[:, : self.lo], obs[:, self.hi :]], dim=1).unsqueeze(0).expand(n, B, -1)
    return torch.cat([feats, rest], dim=-1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--updates", type=int, default=30)
    args = parser.parse_args()
    torch.set_num_threads(1)
    config = TD3Config(kind="td3", cln=True, lidar_slice=(0, 190), n_step=3, prioritized=True)
    agent = TD3(config, OBS_DIM, ACT_DIM, seed=0)
    batch = random_batch(BATCH, OBS_DIM, ACT_DIM, seed=0)
    forwards = {"grouped": grouped_forward, "members": networks.CLNEncoder.forward}
    rates: dict[str, list[float]] = {name: [] for name in forwards}
    for _ in range(args.rounds):
        for name, forward in forwards.items():
            networks.CLNEncoder.forward = forward  # type: ignore[method-assign]
            for i in range(4):  # warm-up after the switch
                agent.update(batch, i)
            start = time.perf_counter()
            for i in range(args.updates):
                agent.update(batch, i)
            rates[name].append(args.updates / (time.perf_counter() - start))
    for name, values in rates.items():
        rounds = [round(v, 1) for v in values]
        print(f"{name:8s} median {statistics.median(values):6.2f} updates/s  rounds {rounds}")


if __name__ == "__main__":
    main()
