"""Networks and configs: IPAPRec, CLN, the ensembles, the MLP; config validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F  # noqa: N812
from pydantic import TypeAdapter, ValidationError

from prsa_cli.agents.config import AgentConfig, IRSACConfig, SACConfig, TD3Config
from prsa_cli.agents.networks import (
    IPAPREC_ALPHA_MIN,
    CLNEncoder,
    EnsembleConv1d,
    EnsembleCritic,
    EnsembleLinear,
    IPAPRec,
    SquashedGaussianActor,
    mlp,
    squashed_gaussian,
)
from tests.agents.reference import mlp_np, np_params

ALPHA_MIN_F32 = float(torch.tensor(IPAPREC_ALPHA_MIN))  # the bound as float32 represents it


def test_ipaprec_applies_reciprocal_to_the_slice_only() -> None:
    layer = IPAPRec(n_members=2, obs_dim=5, lidar_slice=(1, 4), alpha_init=0.5)
    obs = torch.tensor([[9.0, 1.0, 2.0, 3.0, -7.0]])
    out = layer(obs)
    assert out.shape == (2, 1, 5)
    alpha = layer.alpha()
    torch.testing.assert_close(alpha, torch.full((2,), 0.5))
    torch.testing.assert_close(out[0, 0], torch.tensor([9.0, 1 / 1.5, 1 / 2.5, 1 / 3.5, -7.0]))


def test_ipaprec_alpha_is_learnable_and_bounded_below() -> None:
    layer = IPAPRec(1, 3, (0, 3), alpha_init=1e-8)
    assert float(layer.alpha().detach()[0]) >= ALPHA_MIN_F32
    with torch.no_grad():
        layer.rho.fill_(-1e4)  # as far down as an optimizer could push it
    assert float(layer.alpha().detach()[0]) >= ALPHA_MIN_F32
    layer = IPAPRec(1, 3, (0, 3), alpha_init=2.0)
    layer(torch.rand(4, 3) + 0.2).sum().backward()
    assert layer.rho.grad is not None and float(layer.rho.grad[0]) != 0.0
    assert math.isclose(float(layer.alpha().detach()[0]), 2.0, rel_tol=1e-6)


def test_cln_members_equal_one_grouped_convolution_over_their_stacked_weights() -> None:
    """The encoder runs its members one by one; torch's grouped convolution over the stacked
    weights (member m's channels in group m) is the reference, forward and weight gradients
    (equal to float32 rounding: the two paths may pick different oneDNN kernels)."""
    torch.manual_seed(0)
    enc = CLNEncoder(n_members=2, obs_dim=12, lidar_slice=(0, 10), channels=(3, 4), kernel=3, stride=2)
    obs = torch.randn(5, 12)
    out = enc(obs)
    assert out.shape == (2, 5, enc.out_dim) and enc.out_dim == 4 * 1 + 2  # L: 10 → 4 → 1
    x = obs[:, None, :10].expand(5, 2, 10)
    for conv in enc.convs:
        assert isinstance(conv, EnsembleConv1d)
        x = F.relu(F.conv1d(x, conv.weight.flatten(0, 1), conv.bias.flatten(), stride=2, groups=2))
    ref = torch.cat([x.reshape(5, 2, -1).transpose(0, 1), obs[:, 10:].expand(2, 5, 2)], dim=-1)
    torch.testing.assert_close(out, ref)
    grads = torch.autograd.grad(out.square().sum(), list(enc.parameters()))
    ref_grads = torch.autograd.grad(ref.square().sum(), list(enc.parameters()))
    for g, g_ref in zip(grads, ref_grads, strict=True):
        torch.testing.assert_close(g, g_ref)
    # the first member alone is the first slice of the full ensemble
    torch.testing.assert_close(enc(obs, members=1), out[:1], rtol=0, atol=0)


def _grouped_convs(n: int, channels: tuple[int, ...], kernel: int, stride: int) -> torch.nn.ModuleList:
    """The CLN's layers as checkpoints before the stacked layout held them: one nn.Conv1d per
    layer with groups=n (``tests/agents/data/td3_cln_grouped_60.pt`` is a real one)."""
    convs, c_in = torch.nn.ModuleList(), 1
    for c_out in channels:
        convs.append(torch.nn.Conv1d(n * c_in, n * c_out, kernel, stride, groups=n))
        c_in = c_out
    return convs


def test_cln_draws_the_initial_weights_of_the_grouped_layout() -> None:
    """The same seed gives the same initial networks, and leaves torch's RNG where the grouped
    nn.Conv1d layers left it, so seeded runs train what they trained before the change."""
    torch.manual_seed(5)
    grouped, after_grouped = _grouped_convs(2, (3, 4), 3, 2), torch.rand(4)
    torch.manual_seed(5)
    stacked, after_stacked = CLNEncoder(2, 12, (0, 10), (3, 4), 3, 2).convs, torch.rand(4)
    assert torch.equal(after_grouped, after_stacked)
    for old, new in zip(grouped.parameters(), stacked.parameters(), strict=True):
        assert new.shape[0] == 2 and torch.equal(old.flatten(), new.flatten())


def test_cln_loads_a_grouped_layout_state_dict_and_computes_its_convolution() -> None:
    torch.manual_seed(6)
    grouped = _grouped_convs(2, (3, 4), 3, 2)
    enc = CLNEncoder(2, 12, (0, 10), (3, 4), 3, 2)
    enc.load_state_dict({f"convs.{k}": v for k, v in grouped.state_dict().items()})
    obs = torch.randn(5, 12)
    x = obs[:, None, :10].expand(5, 2, 10)
    for conv in grouped:
        x = F.relu(conv(x))
    torch.testing.assert_close(enc(obs)[..., :4], x.reshape(5, 2, -1).transpose(0, 1))
    too_small = {k: v[:2] for k, v in grouped.state_dict().items()}
    with pytest.raises(RuntimeError, match="size mismatch"):
        enc.load_state_dict({f"convs.{k}": v for k, v in too_small.items()})


def test_critic_first_member_alone_equals_the_ensembles_first_row() -> None:
    torch.manual_seed(1)
    for encoder in (None, CLNEncoder(2, 12, (0, 10), (3, 4), 3, 2), IPAPRec(2, 12, (0, 10), 1.0)):
        critic = EnsembleCritic(12, 2, (8, 8), encoder)
        obs, act = torch.rand(6, 12), torch.rand(6, 2)
        torch.testing.assert_close(critic(obs, act, members=1), critic(obs, act)[:1])
    with pytest.raises(ValueError, match="members"):
        critic(obs, act, members=3)


@pytest.mark.parametrize("layer_norm", [False, True])
def test_mlp_is_the_layer_stack_of_its_numpy_reference_and_its_relus_run_in_place_exactly(
    layer_norm: bool,
) -> None:
    """Linear (LayerNorm) ReLU ... Linear, as ``reference.mlp_np`` computes it in float64; the
    in-place ReLUs give the bits of out-of-place ones (the same layers), outputs and gradients."""
    torch.manual_seed(2)
    net = mlp(7, (16, 16), 3, layer_norm)
    kinds = [type(layer).__name__ for layer in net]
    hidden = ["Linear", "LayerNorm", "ReLU"] if layer_norm else ["Linear", "ReLU"]
    assert kinds == [*hidden, *hidden, "Linear"]
    x = torch.randn(9, 7, requires_grad=True)
    out = net(x)
    ref = mlp_np(np_params(net), "", x.detach().double().numpy(), 3, layer_norm)
    np.testing.assert_allclose(out.detach().double().numpy(), ref, rtol=1e-5, atol=1e-5)
    out_of_place = torch.nn.Sequential(
        *(torch.nn.ReLU() if isinstance(layer, torch.nn.ReLU) else layer for layer in net)
    )
    out_ref = out_of_place(x)
    assert torch.equal(out, out_ref)
    grads = torch.autograd.grad(out.square().sum(), [x, *net.parameters()])
    grads_ref = torch.autograd.grad(out_ref.square().sum(), [x, *out_of_place.parameters()])
    assert all(torch.equal(g, r) for g, r in zip(grads, grads_ref, strict=True))


def test_actor_sample_action_is_the_action_of_its_forward_exactly() -> None:
    torch.manual_seed(3)
    actor = SquashedGaussianActor(6, 2, (8, 8), None)
    obs, eps = torch.randn(5, 6), torch.randn(5, 2)
    action, log_prob = actor(obs, eps)
    assert torch.equal(actor.sample_action(obs, eps), action)
    mean, log_std = actor.dist_params(obs)
    assert torch.equal(squashed_gaussian(mean, log_std, eps)[1], log_prob)


def test_ensemble_linear_full_ensemble_equals_the_sliced_path_exactly() -> None:
    """All members run on the whole weights (no slice, so no slice in the backward either);
    the result and gradients are those of the explicitly sliced computation."""
    torch.manual_seed(4)
    layer = EnsembleLinear(2, 5, 3)
    x = torch.randn(2, 4, 5)
    out = layer(x)
    ref = torch.baddbmm(layer.bias[:2], x, layer.weight[:2])
    assert torch.equal(out, ref)
    grads = torch.autograd.grad(out.sum(), [layer.weight, layer.bias])
    grads_ref = torch.autograd.grad(ref.sum(), [layer.weight, layer.bias])
    assert all(torch.equal(g, r) for g, r in zip(grads, grads_ref, strict=True))
    assert torch.equal(layer(x[:1]), out[:1])


def test_configs_forbid_extra_fields_and_check_ranges() -> None:
    with pytest.raises(ValidationError, match="extra"):
        SACConfig(lr=1e-3)  # type: ignore[call-arg]
    with pytest.raises(ValidationError):
        SACConfig(gamma=1.5)
    with pytest.raises(ValidationError):
        SACConfig(actor_hidden=(256, 0))
    with pytest.raises(ValidationError, match="lidar_slice"):
        SACConfig(ipaprec=True)
    with pytest.raises(ValidationError, match="lidar_slice"):
        TD3Config(cln=True)
    with pytest.raises(ValidationError, match="batch_size"):
        SACConfig(batch_size=512, buffer_size=100)
    with pytest.raises(ValidationError):
        IRSACConfig(icm_sigma=1.5)
    cfg = SACConfig()
    with pytest.raises(ValidationError):
        cfg.gamma = 0.5  # type: ignore[misc]  # frozen


def test_discriminated_union_picks_the_model_by_kind() -> None:
    adapter: TypeAdapter[SACConfig | IRSACConfig | TD3Config] = TypeAdapter(AgentConfig)
    assert isinstance(adapter.validate_python({"kind": "irsac", "icm_lambda": 0.5}), IRSACConfig)
    td3 = adapter.validate_python({"kind": "td3", "cln": True, "lidar_slice": [0, 38], "n_step": 3})
    assert isinstance(td3, TD3Config) and td3.lidar_slice == (0, 38)
    assert adapter.validate_python({"kind": "sac", "actor_hidden": [64, 64]}).actor_hidden == (64, 64)
    with pytest.raises(ValidationError):
        adapter.validate_python({"kind": "ppo"})


def test_config_module_does_not_import_torch() -> None:
    import subprocess
    import sys

    code = "import sys, prsa_cli.agents.config; print('torch' in sys.modules)"
    assert (
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout.strip()
        == "False"
    )
