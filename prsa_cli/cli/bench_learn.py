"""``prsa bench learn``: time to a trained policy, ours and the SB3/SBX peers side by side
(the peers with their libraries' defaults, and with our ``sac``'s hyperparameters).

Registered on the ``prsa bench`` group by :mod:`prsa_cli.cli.bench`; torch, JAX and the
env are imported only in the worker processes.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from prsa_cli.cli.common import SetOption, friendly_errors, int_list, print_json
from prsa_cli.errors import input_error

if TYPE_CHECKING:
    from prsa_cli.bench.learn import LearnBenchResult


def register(bench_app: typer.Typer) -> None:
    """Add the ``learn`` command to ``prsa bench``."""
    bench_app.command("learn")(bench_learn_command)


def _minutes(value: float | None) -> str:
    return "—" if value is None else f"{value:.2f}"


@friendly_errors
def bench_learn_command(
    agents: Annotated[
        str | None,
        typer.Option(
            "--agents",
            help="Comma-separated subset of irsac,sac,itd3,sb3_sac,sbx_sac,sb3_sac_matched,sbx_sac_matched "
            "(*_matched: the peer with our sac's hyperparameters). Default: all but itd3.",
        ),
    ] = None,
    seeds: Annotated[str, typer.Option("--seeds", help="Comma-separated seeds, e.g. 0,1,2.")] = "0,1,2",
    steps: Annotated[
        int | None,
        typer.Option("--steps", min=1, help="Env steps per run of ours (default: the spec's budget)."),
    ] = None,
    peer_steps: Annotated[
        int | None, typer.Option("--peer-steps", min=1, help="Env steps per peer run (default: --steps).")
    ] = None,
    eval_every: Annotated[
        int, typer.Option("--eval-every", min=1, help="Env steps between evaluations (off the clock).")
    ] = 10_000,
    episodes: Annotated[
        int, typer.Option("--episodes", min=1, help="Fixed `train` tasks per evaluation (task seed 0).")
    ] = 100,
    jobs: Annotated[int, typer.Option("--jobs", "-j", min=1, help="Runs side by side, one per core.")] = 2,
    spec: Annotated[
        Path, typer.Option("--spec", help="Spec file whose configurations our agents use.")
    ] = Path("experiments.toml"),
    overrides: SetOption = None,
    smoke: Annotated[
        bool,
        typer.Option("--smoke", help="A seconds-long check of the whole pipeline (600 steps, 3 tasks)."),
    ] = False,
    out: Annotated[
        Path | None, typer.Option("--out", help="Also write the JSON result to this file (atomically).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of tables.")] = False,
) -> None:
    """Train each agent per seed, evaluate every N steps on `train`, report time to SR 0.8 / 0.9."""
    from prsa_cli.bench.learn import DEFAULT_AGENTS, SMOKE, bench_learn, plan_jobs

    chosen = _agents(agents or ",".join(DEFAULT_AGENTS))
    seed_list = sorted(set(int_list(seeds, "--seeds", minimum=0, example="0,1,2")))
    extra = _overrides(overrides, chosen)
    if smoke:
        steps, peer_steps = SMOKE["steps"], SMOKE["steps"]
        eval_every, episodes = SMOKE["eval_every"], SMOKE["eval_episodes"]
    steps = steps or _spec_budget(spec, extra, seed_list[0], chosen)
    planned = plan_jobs(
        chosen,
        seed_list,
        steps=steps,
        peer_steps=peer_steps or steps,
        eval_every=eval_every,
        eval_episodes=episodes,
        spec_path=spec,
        overrides=extra,
        learning_starts=SMOKE["learning_starts"] if smoke else None,
    )
    result = bench_learn(planned, jobs=jobs, progress=lambda line: typer.echo(line, err=True))
    _report(result, smoke=smoke, out=out, as_json=as_json)


def _overrides(overrides: list[str] | None, agents: list[str]) -> list[str]:
    """The --set options, which only our agents (and the matched peers, which copy sac's) take."""
    from prsa_cli.bench.learn import takes_overrides

    extra = list(overrides or [])
    if extra and not any(takes_overrides(a) for a in agents):
        raise input_error(
            None,
            "--set",
            "--set changes our agents' configuration (and the matched peers'), "
            "and --agents names none of them",
            "add irsac, sac, itd3 or a *_matched peer to --agents, or drop --set "
            "(the peers with their defaults keep them)",
        )
    return extra


def _report(result: LearnBenchResult, *, smoke: bool, out: Path | None, as_json: bool) -> None:
    """The JSON document to ``out`` (atomically), and JSON or tables to stdout."""
    doc = {"benchmark": "learn", "smoke": smoke, **result.model_dump()}
    if out is not None:
        from prsa_cli.fileio import atomic_write

        atomic_write(out, json.dumps(doc, indent=2) + "\n")
    if as_json:
        print_json(doc)
    else:
        _print_tables(result)


def _agents(text: str) -> list[str]:
    from prsa_cli.bench.learn import AGENTS, missing_peers

    chosen = [a.strip() for a in text.split(",") if a.strip()]
    bad = [a for a in chosen if a not in AGENTS]
    if bad or not chosen:
        raise input_error(None, "--agents", f"unknown agent(s) {bad}", f"choose from {','.join(AGENTS)}")
    missing = missing_peers(chosen)
    if missing:
        raise input_error(
            None,
            "--agents",
            f"the peer package(s) {missing} are not installed",
            "pip install -e '.[bench]', or leave the peer out of --agents",
        )
    return chosen


def _spec_budget(spec: Path, overrides: list[str], seed: int, agents: list[str]) -> int:
    """The spec's own training budget: that of our first chosen agent's configuration (the
    paper's, ``table4/prsa``, when only peers run). Resolving it validates the overrides too."""
    from prsa_cli.bench.learn import OURS
    from prsa_cli.experiments.spec import load_experiment

    ours = [a for a in agents if a in OURS]
    exp, name = OURS[ours[0]] if ours else OURS["irsac"]
    resolved = load_experiment(spec, exp, overrides=overrides, seeds=[seed], configurations=[name])
    return resolved.runs()[0].configuration.training.total_steps


def _print_tables(result: LearnBenchResult) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    runs = Table(title=f"prsa bench learn: {result.env}; SR on {result.eval_episodes} fixed train tasks")
    columns = ["agent", "seed", "steps → 0.8", "min → 0.8", "steps → 0.9", "min → 0.9"]
    columns += ["final SR", "train min"]
    for column in columns:
        if column == "agent":  # a name in full, however narrow the terminal
            runs.add_column(column, min_width=max(len(r.agent) for r in result.runs), no_wrap=True)
        else:
            runs.add_column(column, justify="right")
    for r in result.runs:
        s8, s9 = r.steps_to["0.8"], r.steps_to["0.9"]
        runs.add_row(
            r.agent,
            str(r.seed),
            "—" if s8 is None else f"{s8:,}",
            _minutes(r.minutes_to["0.8"]),
            "—" if s9 is None else f"{s9:,}",
            _minutes(r.minutes_to["0.9"]),
            f"{r.final_sr:.2f}",
            f"{r.train_minutes:.2f}",
        )
    console.print(runs)
    ratios = Table(title="time to SR 0.9: peer's median / our worst seed (> 1: ours is faster)")
    names = max((len(q.peer) for q in result.ratios), default=4)
    ratios.add_column("agent", no_wrap=True)
    ratios.add_column("peer", min_width=names, no_wrap=True)
    ratios.add_column("peer settings")  # the peer's hyperparameters: its library's, or our sac's
    for column in ("peer median min", "our worst min", "ratio", "target"):
        ratios.add_column(column, justify="right")
    settings = {"defaults": "library defaults", "matched": "our sac's"}
    for q in result.ratios:
        target = ""
        if q.target is not None:
            target = f"≥ {q.target:.1f} " + ("[green]met[/]" if q.met else "[red]missed[/]")
        ratio = "—" if q.ratio is None else f"{q.ratio:.2f}"
        ratios.add_row(
            q.agent,
            q.peer,
            settings[q.settings],
            _minutes(q.peer_median_minutes),
            _minutes(q.agent_worst_minutes),
            ratio,
            target,
        )
    console.print(ratios)
    for agent, given in result.peer_settings.items():
        if given.unmatched:  # settings of our sac that the matched peer has no argument for
            console.print(f"{agent} differs from our sac in: " + "; ".join(given.unmatched))
    console.print(
        f"{result.jobs} runs side by side, one thread each; wall time {result.wall_minutes:.1f} min; "
        f"load average (1 min) before/after {result.load_average_1min_before:.2f} / "
        f"{result.load_average_1min_after:.2f}; {result.cpu_count} × {result.cpu_model}, "
        f"commit {(result.commit or 'unknown')[:12]}"
    )
