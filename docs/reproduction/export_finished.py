"""Export (and optionally commit) each configuration of the reproduction whose seeds are done.

    python docs/reproduction/export_finished.py [--commit] [--watch SECONDS]

A configuration is done when every seed of experiments.toml has a FINISHED training run
and a FINISHED evaluation run. Its bundle, docs/reproduction/bundles/<exp>-<config>.zip,
is written with `prsa export --exp EXP --config CONFIG` when it is missing or differs
from what the store now holds. With --commit, each new or changed bundle is committed on
its own (`git commit -- <that file>`), so a lost machine costs at most one configuration.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BUNDLES = ROOT / "docs" / "reproduction" / "bundles"
EXPERIMENTS = ("table4", "table3", "fig10")


def prsa(*args: str) -> str:
    exe = Path(sys.executable).parent / "prsa"
    return subprocess.run([str(exe), *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout


def planned() -> dict[tuple[str, str], set[str]]:
    from prsa_cli.experiments.spec import load_experiment

    out: dict[tuple[str, str], set[str]] = {}
    for name in EXPERIMENTS:
        spec = load_experiment(ROOT / "experiments.toml", name)
        for config in spec.configurations:
            out[(spec.tracking_name, config.name)] = {str(s) for s in spec.seeds}
    return out


def done_configurations() -> list[tuple[str, str]]:
    rows = json.loads(prsa("runs", "--json", "--all"))
    trained: dict[tuple[str, str], set[str]] = defaultdict(set)
    evaluated: dict[tuple[str, str], set[str]] = defaultdict(set)
    train_ids = {}
    for r in rows:
        if r["run_type"] == "train" and r["status"] == "FINISHED":
            trained[(r["experiment"], r["configuration"])].add(r["seed"])
            train_ids[r["run_id"]] = (r["experiment"], r["configuration"], r["seed"])
    for r in rows:
        if r["run_type"] == "eval" and r["status"] == "FINISHED" and r["parent"] in train_ids:
            exp, config, seed = train_ids[r["parent"]]
            evaluated[(exp, config)].add(seed)
    return [key for key, seeds in planned().items() if seeds <= trained[key] and seeds <= evaluated[key]]


def export(exp: str, config: str, commit: bool) -> None:
    target = BUNDLES / f"{exp}-{config}.zip"
    fresh = BUNDLES / f".{exp}-{config}.new.zip"
    prsa("export", "--exp", exp, "--config", config, str(fresh))
    if target.exists() and target.read_bytes() == fresh.read_bytes():
        fresh.unlink()
        return
    fresh.replace(target)
    size_mb = target.stat().st_size / 1e6
    print(f"{time.strftime('%H:%M:%S')} exported {target.relative_to(ROOT)} ({size_mb:.2f} MB)", flush=True)
    if commit:
        rel = str(target.relative_to(ROOT))
        subprocess.run(["git", "add", rel], cwd=ROOT, check=True)
        subprocess.run(
            ["git", "commit", "-q", "-m", f"reproduction: bundle {exp}/{config}", "--", rel],
            cwd=ROOT,
            check=True,
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--commit", action="store_true")
    parser.add_argument("--watch", type=float, default=0.0, help="repeat every this many seconds")
    args = parser.parse_args()
    BUNDLES.mkdir(parents=True, exist_ok=True)
    while True:
        for exp, config in done_configurations():
            export(exp, config, args.commit)
        if not args.watch:
            return
        time.sleep(args.watch)


if __name__ == "__main__":
    main()
