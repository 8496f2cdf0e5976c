"""Latency of an exported policy at batch 1: what a robot's control loop pays per action.

Times, per call, on observations recorded from the env: the ONNX Runtime session
(one intra-op thread, as :class:`~prsa_cli.deploy.runtime.PolicyRuntime` runs it), the
torch actor it was exported from (one thread, inference mode), and the runtime's
scan → observation step. Reports the median and the 99th percentile in microseconds.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel


class Latency(BaseModel):
    median_us: float
    p99_us: float
    calls: int


class OnnxBench(BaseModel):
    policy: str
    obs_dim: int
    onnx: Latency
    torch: Latency
    observation: Latency


def _time(fn: Any, inputs: list[Any], repeats: int) -> Latency:
    for x in inputs[:50]:  # warm-up
        fn(x)
    samples = []
    for _ in range(repeats):
        for x in inputs:
            t0 = time.perf_counter_ns()
            fn(x)
            samples.append(time.perf_counter_ns() - t0)
    arr = np.asarray(samples, dtype=np.float64) / 1e3
    return Latency(median_us=float(np.median(arr)), p99_us=float(np.percentile(arr, 99)), calls=len(samples))


def bench_onnx(policy_name: str, observations: int = 500, repeats: int = 4) -> OnnxBench:
    import torch

    from prsa_cli.deploy.onnx_policy import deterministic_module, export_onnx
    from prsa_cli.deploy.runtime import PolicyRuntime
    from prsa_cli.evaluation.episodes import make_env
    from prsa_cli.experiments.spec import RunSpec
    from prsa_cli.policies import resolve

    torch.set_num_threads(1)
    policy = resolve(policy_name)
    config = RunSpec.model_validate(policy.run_spec).configuration
    env = make_env(config, "train", seed=0)
    states: list[tuple[Any, ...]] = []
    obs_list: list[np.ndarray[Any, Any]] = []
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    while len(obs_list) < observations:
        sim = env.sim
        x, y, yaw = sim.pose
        goal = env.goal
        states.append((sim.ranges.copy(), x, y, yaw, goal[0], goal[1], sim.v, sim.w))
        obs_list.append(obs.reshape(1, -1).astype(np.float32))
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()
    with tempfile.TemporaryDirectory(prefix="prsa-bench-onnx-") as tmp:
        export_onnx(policy, Path(tmp))
        runtime = PolicyRuntime.load(tmp)
        onnx = _time(runtime.act_on, [o[0] for o in obs_list], repeats)
        module = deterministic_module(policy)
        with torch.inference_mode():
            tensors = [torch.from_numpy(o) for o in obs_list]
            torch_latency = _time(module, tensors, repeats)
        observe = _time(lambda s: runtime.observe(*s), states, repeats)
    return OnnxBench(
        policy=policy_name, obs_dim=policy.dims[0], onnx=onnx, torch=torch_latency, observation=observe
    )
