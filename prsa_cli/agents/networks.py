"""Networks: MLPs, the tanh-squashed Gaussian actor, the twin-critic ensemble, the IPAPRec
input layer and the 1-D convolutional laser encoder (CLN).

Ensembles: on a 2-core CPU most of the time of a small-network update is per-op overhead,
so the twin critics are one *ensemble*: each layer stacks its ``n`` members' weights on a
leading axis (``(n, in, out)`` for a linear layer, ``(n, c_out, c_in, k)`` for a
convolution) and runs them together where one op can (``torch.baddbmm`` for the linear
layers). The CLN's convolutions run member by member, one ``conv1d`` each: on this
project's 2-core AMD EPYC the TD3 update ran 1.12× faster so than as one grouped
convolution (docs/agents.md, ITD3-CLN). Every ensemble can run its first ``members``
networks only: TD3's actor step needs Q_1 alone.

The actor's loss goes through the critics inside :func:`frozen`: their parameters do not
require gradients there, so the loss back-propagates into the actions only and autograd
skips the critics' weight-gradient matmuls (which the actor step would throw away).

Every ReLU runs in place on the fresh output of the layer before it (``linear``, ``baddbmm``,
``conv1d``, ``layer_norm``), whose backward does not read that output: the same bits without
one allocation and one pass over memory per hidden layer (docs/agents.md).
Autograd refuses, loudly, any in-place change to a tensor a backward still needs.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Sequence
from itertools import pairwise
from typing import Any

import torch
import torch.nn.functional as F  # noqa: N812 (the usual alias)
from torch import Tensor, nn

LOG_STD_MIN = -20.0  # clamp of the actor's log-std (Haarnoja et al. 2018, softlearning)
LOG_STD_MAX = 2.0
IPAPREC_ALPHA_MIN = 1e-8  # [m] the IPAPRec offset α stays ≥ this, so 1/(x + α) ≤ 1e8 for ranges x ≥ 0
_LOG_2PI = math.log(2.0 * math.pi)
_LOG_2 = math.log(2.0)


@contextlib.contextmanager
def frozen(module: nn.Module) -> Iterator[None]:
    """Within the block, ``module``'s parameters do not require gradients: a loss computed
    through it back-propagates into its inputs only (the standard SAC/TD3 actor step)."""
    params = [p for p in module.parameters() if p.requires_grad]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in params:
            p.requires_grad_(True)


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int, layer_norm: bool = False) -> nn.Sequential:
    """``Linear-ReLU`` stack ending in a plain ``Linear`` to ``out_dim``; ``layer_norm``
    puts a LayerNorm (no affine) between each hidden ``Linear`` and its ReLU."""
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden:
        layers.append(nn.Linear(last, width))
        if layer_norm:
            layers.append(nn.LayerNorm(width, elementwise_affine=False))
        layers.append(nn.ReLU(inplace=True))  # on a fresh output (see the module docstring)
        last = width
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


# ---------------------------------------------------------------------------------------
# Input encoders. Each maps obs (B, obs_dim) to per-member features (n, B, out_dim).
# ---------------------------------------------------------------------------------------


class IPAPRec(nn.Module):
    """IPAPRec layer (Zhang et al., the paper's ref. [9]): h = 1/(x + α) on ``obs[lo:hi]``.

    One learnable offset α ≥ 1e-8 per member network, parameterised as
    α = 1e-8 + softplus(ρ) so it can never cross its bound. Entries outside the slice
    pass through unchanged.
    """

    def __init__(self, n_members: int, obs_dim: int, lidar_slice: tuple[int, int], alpha_init: float) -> None:
        super().__init__()
        lo, hi = lidar_slice
        if not 0 <= lo < hi <= obs_dim:
            raise ValueError(f"lidar_slice {lidar_slice} does not fit an observation of {obs_dim} values")
        self.lo, self.hi, self.n = lo, hi, n_members
        self.out_dim = obs_dim
        # inverse softplus of (alpha_init - 1e-8); alpha_init is validated ≥ 1e-8 by the config.
        target = max(alpha_init - IPAPREC_ALPHA_MIN, 1e-12)
        rho0 = target + math.log(-math.expm1(-target))
        self.rho = nn.Parameter(torch.full((n_members,), rho0))

    def alpha(self) -> Tensor:
        """The offsets α, shape ``(n,)``."""
        return IPAPREC_ALPHA_MIN + F.softplus(self.rho)

    def forward(self, obs: Tensor, members: int | None = None) -> Tensor:
        n, (B, _) = members or self.n, obs.shape
        alpha = self.alpha()[:n].view(n, 1, 1)
        rec = 1.0 / (obs[:, self.lo : self.hi].unsqueeze(0) + alpha)  # (n, B, hi-lo)
        head = obs[:, : self.lo].unsqueeze(0).expand(n, B, self.lo)
        tail = obs[:, self.hi :].unsqueeze(0).expand(n, B, obs.shape[1] - self.hi)
        return torch.cat([head, rec, tail], dim=-1)


class EnsembleConv1d(nn.Module):
    """``n`` independent 1-D convolutions (no padding), their weights stacked ``(n, c_out, c_in, k)``.

    Member m convolves its own input with ``weight[m]`` and ``bias[m]``: (B, c_in, L) →
    (B, c_out, (L - k) // stride + 1). Initialised as ``nn.Conv1d`` initialises each member,
    drawn over the members together (all weights of the layer, then all biases).
    """

    def __init__(self, n: int, c_in: int, c_out: int, kernel: int, stride: int) -> None:
        super().__init__()
        self.stride = stride
        self.weight = nn.Parameter(torch.empty(n, c_out, c_in, kernel))
        self.bias = nn.Parameter(torch.empty(n, c_out))
        nn.init.kaiming_uniform_(self.weight.view(n * c_out, c_in, kernel), a=math.sqrt(5))
        bound = 1.0 / math.sqrt(c_in * kernel)  # 1/sqrt(fan_in), as nn.Conv1d
        nn.init.uniform_(self.bias, -bound, bound)
        self.register_load_state_dict_pre_hook(_ungroup_conv_state)  # type: ignore[no-untyped-call]

    def forward(self, xs: Sequence[Tensor]) -> list[Tensor]:
        """One input per member, for the first ``len(xs)`` members."""
        return [F.conv1d(x, self.weight[m], self.bias[m], self.stride) for m, x in enumerate(xs)]


def _ungroup_conv_state(module: nn.Module, state: dict[str, Any], prefix: str, *_: Any) -> None:
    """Checkpoints written before the members' weights were stacked hold each layer as one
    grouped ``nn.Conv1d`` (``groups=n``): weight ``(n·c_out, c_in, k)`` and bias ``(n·c_out,)``,
    member after member, so the same numbers in the same order; they load as views in the
    stacked shape. A tensor of another size is left for ``load_state_dict`` to refuse."""
    assert isinstance(module, EnsembleConv1d)
    for name in ("weight", "bias"):
        value, own = state.get(prefix + name), getattr(module, name)
        if isinstance(value, Tensor) and value.dim() == own.dim() - 1 and value.numel() == own.numel():
            state[prefix + name] = value.reshape(own.shape)


class CLNEncoder(nn.Module):
    """Channel-based convolutional laser network (our documented reading of ITD3-CLN).

    The LiDAR slice of the observation is a 1-channel signal; 1-D convolutions (ReLU)
    turn it into ``channels[-1]`` feature maps, which are flattened (channel-major) and
    concatenated with the rest of the observation. Each of the ``n`` member networks has
    its own convolutions (:class:`EnsembleConv1d`).
    """

    def __init__(
        self,
        n_members: int,
        obs_dim: int,
        lidar_slice: tuple[int, int],
        channels: Sequence[int],
        kernel: int,
        stride: int,
    ) -> None:
        super().__init__()
        lo, hi = lidar_slice
        if not 0 <= lo < hi <= obs_dim:
            raise ValueError(f"lidar_slice {lidar_slice} does not fit an observation of {obs_dim} values")
        self.lo, self.hi, self.n = lo, hi, n_members
        self.convs = nn.ModuleList()
        length, c_in = hi - lo, 1
        for c_out in channels:
            k = min(kernel, length)  # a kernel longer than the signal would leave nothing
            self.convs.append(EnsembleConv1d(n_members, c_in, c_out, k, stride))
            length = (length - k) // stride + 1
            c_in = c_out
        self.feature_dim = c_in * length
        self.out_dim = self.feature_dim + obs_dim - (hi - lo)

    def forward(self, obs: Tensor, members: int | None = None) -> Tensor:
        n, B = members or self.n, obs.shape[0]
        signal = obs[:, self.lo : self.hi].unsqueeze(1)  # (B, 1, L): the same input for every member
        xs = [signal] * n
        for conv in self.convs:
            xs = [F.relu(x, inplace=True) for x in conv(xs)]
        features = torch.stack([x.flatten(1) for x in xs])  # (n, B, C·L')
        rest = torch.cat([obs[:, : self.lo], obs[:, self.hi :]], dim=1).unsqueeze(0).expand(n, B, -1)
        return torch.cat([features, rest], dim=-1)


Encoder = IPAPRec | CLNEncoder


# ---------------------------------------------------------------------------------------
# Actors
# ---------------------------------------------------------------------------------------


def _presquash(mean: Tensor, log_std: Tensor, eps: Tensor) -> Tensor:
    """u = μ + σ·ε, the Gaussian sample before its tanh: one expression for training and acting."""
    return mean + log_std.exp() * eps


def squashed_gaussian(mean: Tensor, log_std: Tensor, eps: Tensor) -> tuple[Tensor, Tensor]:
    """Reparameterised sample a = tanh(μ + σ·ε) and its log-density log π(a|s).

    Change of variables for the tanh squashing (Haarnoja et al. 2018, appendix C):
    log π(a) = Σ_i [log N(u_i; μ_i, σ_i) - log(1 - tanh²(u_i))], with the numerically
    stable log(1 - tanh² u) = 2·(log 2 - u - softplus(-2u)). Returns (a, log π) with
    shapes (B, A) and (B,).
    """
    u = _presquash(mean, log_std, eps)
    gauss = -0.5 * eps.pow(2) - log_std - 0.5 * _LOG_2PI
    log_det = 2.0 * (_LOG_2 - u - F.softplus(-2.0 * u))
    return torch.tanh(u), (gauss - log_det).sum(dim=-1)


class SquashedGaussianActor(nn.Module):
    """SAC policy: MLP trunk → (μ, log σ) → tanh-squashed Gaussian on [-1, 1]^A."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int], encoder: Encoder | None) -> None:
        super().__init__()
        self.encoder = encoder
        in_dim = obs_dim if encoder is None else encoder.out_dim
        self.net = mlp(in_dim, hidden, 2 * act_dim)  # one head for μ and log σ: one matmul
        self.act_dim = act_dim

    def _features(self, obs: Tensor) -> Tensor:
        return obs if self.encoder is None else self.encoder(obs)[0]

    def dist_params(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        """(μ, log σ) with log σ clamped to [LOG_STD_MIN, LOG_STD_MAX]."""
        mean, log_std = self.net(self._features(obs)).chunk(2, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def forward(self, obs: Tensor, eps: Tensor) -> tuple[Tensor, Tensor]:
        """Sample (a, log π(a|s)) with the given standard-normal noise ``eps``."""
        mean, log_std = self.dist_params(obs)
        return squashed_gaussian(mean, log_std, eps)

    def sample_action(self, obs: Tensor, eps: Tensor) -> Tensor:
        """The action of :meth:`forward` without its log-density (what acting needs): the
        same :func:`_presquash` as :func:`squashed_gaussian`, so the same bits."""
        return torch.tanh(_presquash(*self.dist_params(obs), eps))

    def mean_action(self, obs: Tensor) -> Tensor:
        """The deterministic action tanh(μ) used at evaluation (paper section 4.4)."""
        return torch.tanh(self.dist_params(obs)[0])


class DeterministicActor(nn.Module):
    """TD3 policy: MLP → tanh, on [-1, 1]^A."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int],
        encoder: Encoder | None,
        layer_norm: bool = False,
    ) -> None:
        super().__init__()
        self.encoder = encoder
        in_dim = obs_dim if encoder is None else encoder.out_dim
        self.net = mlp(in_dim, hidden, act_dim, layer_norm)

    def preactivation(self, obs: Tensor) -> Tensor:
        """The action before its tanh (what a saturation penalty acts on)."""
        x = obs if self.encoder is None else self.encoder(obs)[0]
        out: Tensor = self.net(x)
        return out

    def forward(self, obs: Tensor) -> Tensor:
        return torch.tanh(self.preactivation(obs))


# ---------------------------------------------------------------------------------------
# Critics
# ---------------------------------------------------------------------------------------


class EnsembleLinear(nn.Module):
    """``n`` independent linear layers run as one batched matmul: (n, B, in) → (n, B, out)."""

    def __init__(self, n: int, in_dim: int, out_dim: int) -> None:
        super().__init__()
        bound = 1.0 / math.sqrt(in_dim)  # the init of nn.Linear, per member
        self.weight = nn.Parameter(torch.empty(n, in_dim, out_dim).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(n, 1, out_dim).uniform_(-bound, bound))

    def forward(self, x: Tensor) -> Tensor:
        """``x`` is (m, B, in) with m ≤ n: the first m members run (slices are views)."""
        m = x.shape[0]
        if m == self.weight.shape[0]:  # no slice: its backward would copy each gradient once more
            return torch.baddbmm(self.bias, x, self.weight)
        return torch.baddbmm(self.bias[:m], x, self.weight[:m])


class EnsembleCritic(nn.Module):
    """``n`` Q-networks Q_k(s, a) evaluated together; returns shape (n, B)."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int],
        encoder: Encoder | None,
        n: int = 2,
        layer_norm: bool = False,
    ) -> None:
        super().__init__()
        self.n = n
        self.encoder = encoder
        self.layer_norm = layer_norm  # LayerNorm (no affine) before each hidden ReLU
        in_dim = (obs_dim if encoder is None else encoder.out_dim) + act_dim
        widths = [in_dim, *hidden, 1]
        self.layers = nn.ModuleList(EnsembleLinear(n, a, b) for a, b in pairwise(widths))

    def forward(self, obs: Tensor, act: Tensor, members: int | None = None) -> Tensor:
        """Q_1..Q_m(s, a) for the first ``members`` critics (default: all n)."""
        n, B = members or self.n, obs.shape[0]
        if not 1 <= n <= self.n:
            raise ValueError(f"members must be in [1, {self.n}], got {n}")
        if self.encoder is None:
            x = torch.cat([obs, act], dim=1).unsqueeze(0).expand(n, B, -1)
        else:
            x = torch.cat([self.encoder(obs, n), act.unsqueeze(0).expand(n, B, -1)], dim=-1)
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < last:
                if self.layer_norm:
                    x = F.layer_norm(x, x.shape[-1:])
                x = F.relu(x, inplace=True)
        return x.squeeze(-1)


def make_encoder(
    n_members: int,
    obs_dim: int,
    *,
    ipaprec: bool = False,
    ipaprec_alpha_init: float = 1.0,
    cln: bool = False,
    cln_channels: Sequence[int] = (16, 32),
    cln_kernel: int = 5,
    cln_stride: int = 2,
    lidar_slice: tuple[int, int] | None = None,
) -> Encoder | None:
    """The input encoder a config asks for (None: the raw observation)."""
    if ipaprec and cln:
        raise ValueError("choose one input encoder: ipaprec or cln")
    if (ipaprec or cln) and lidar_slice is None:
        raise ValueError("an input encoder needs lidar_slice")
    if ipaprec:
        assert lidar_slice is not None
        return IPAPRec(n_members, obs_dim, lidar_slice, ipaprec_alpha_init)
    if cln:
        assert lidar_slice is not None
        return CLNEncoder(n_members, obs_dim, lidar_slice, cln_channels, cln_kernel, cln_stride)
    return None
