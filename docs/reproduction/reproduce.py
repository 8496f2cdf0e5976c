"""The reproduction's bookkeeping: bundles out of the store, and every table and figure back
out of the bundles alone.

    python docs/reproduction/reproduce.py export [--commit] [--watch SECONDS]
    python docs/reproduction/reproduce.py regenerate
    python docs/reproduction/reproduce.py release --tag NAME [--dry-run]

``export``: a configuration is done when every seed of experiments.toml has a FINISHED
training run and a FINISHED evaluation run; its bundle bundles/<exp>-<config>.zip is
written with ``prsa export --exp EXP --config CONFIG`` when missing or different from
what the store now holds. Then everything is regenerated. With ``--commit``, each new
bundle is committed together with the regenerated files (``git commit -- <paths>``: only
those), so a lost machine costs at most one configuration.

``regenerate``: imports every committed bundle into a fresh, temporary store and writes
tables/, figures/ (each PNG with the CSV behind it), cost.md and claims.md from it: what
a fresh clone gets with ``prsa import docs/reproduction/bundles/*`` and the same commands.

``release``: refuses a dirty tree (tracked changes or untracked files not ignored), then
builds everything from the bundles into a temporary folder and refuses when any committed
output differs from it, or when the runs behind any table are not from one clean commit
(each table's provenance line); otherwise it tags HEAD with an annotated tag.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HERE = ROOT / "docs" / "reproduction"
BUNDLES = HERE / "bundles"
EXPERIMENTS = (
    "table4", "table3", "fig10", "table5", "noise-training",
    "robustness", "robustness-planners", "robustness-noise-trained",
)  # fmt: skip
# table -> experiment of its runs
TABLES = {
    "3": "table3", "4": "table4", "5": "table5", "10": "fig10", "11": "fig10", "robustness": "robustness",
}  # fmt: skip
FIGURES: dict[str, tuple[int | str, str | None, str]] = {  # name -> (figure, --exp or None, runs' experiment)
    "fig7": (7, None, "table3"),
    "fig8": (8, None, "table4"),
    "fig9": (9, None, "table4"),
    "fig10": (10, None, "fig10"),
    "fig11": (11, None, "fig10"),
    "fig10-trajectories": (8, "fig10", "fig10"),
    "fig12": (12, None, "table5"),
    "robustness": ("robustness", None, "robustness"),
}
GENERATED = ("tables", "figures", "cost.md", "claims.md")


def prsa(*args: str, env: dict[str, str] | None = None) -> str:
    exe = Path(sys.executable).parent / "prsa"
    done = subprocess.run([str(exe), *args], cwd=ROOT, capture_output=True, text=True, env=env)
    if done.returncode != 0:
        raise SystemExit(f"prsa {' '.join(args)} failed ({done.returncode}):\n{done.stdout}\n{done.stderr}")
    return done.stdout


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


def export(exp: str, config: str) -> Path | None:
    """Write the bundle of one configuration; the path if it is new or changed."""
    target = BUNDLES / f"{exp}-{config}.zip"
    fresh = BUNDLES / f".{exp}-{config}.new.zip"
    prsa("export", "--exp", exp, "--config", config, str(fresh))
    if target.exists() and target.read_bytes() == fresh.read_bytes():
        fresh.unlink()
        return None
    fresh.replace(target)
    size_mb = target.stat().st_size / 1e6
    print(f"{time.strftime('%H:%M:%S')} exported {target.relative_to(ROOT)} ({size_mb:.2f} MB)", flush=True)
    return target


def build(staged: Path) -> dict[str, dict[str, object]]:
    """Every table, figure, cost.md and claims.md from the committed bundles alone, written
    under ``staged``; returns each table's provenance (``prsa table --json``)."""
    bundles = sorted(BUNDLES.glob("*.zip"))
    if not bundles:
        raise SystemExit(f"no bundles in {BUNDLES}")
    # a bundle is named <tracking experiment>-<configuration>.zip, and both may hold hyphens
    tracked = set(TABLES.values()) | {experiment for _, _, experiment in FIGURES.values()}
    have = {e for e in tracked if any(b.name.startswith(f"{e}-") for b in bundles)}
    provenance: dict[str, dict[str, object]] = {}
    with tempfile.TemporaryDirectory(prefix="prsa-reproduce-") as tmp:
        env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
        env["PRSA_RUNS_DIR"] = str(Path(tmp) / "runs")
        prsa("import", *map(str, bundles), env=env)
        for number, experiment in TABLES.items():
            if experiment in have:
                out = json.loads(prsa("table", number, "--out", str(staged / "tables"), "--json", env=env))
                provenance[number] = out["provenance"]
        for name, (figure, exp, experiment) in FIGURES.items():
            if experiment in have:
                extra = ["--exp", exp] if exp else []
                prsa("figure", str(figure), *extra, "--out", str(staged / "figures" / f"{name}.png"), env=env)
        if "robustness" in have:  # issue 34's targets, from the same runs
            script = HERE / "robustness_targets.py"
            target = staged / "tables" / "robustness-targets.md"
            done = subprocess.run(
                [sys.executable, str(script), "--out", str(target)],
                cwd=ROOT,
                capture_output=True,
                text=True,
                env=env,
            )
            if done.returncode != 0:
                raise SystemExit(f"{script.name} failed ({done.returncode}):\n{done.stdout}\n{done.stderr}")
        prsa("cost", "--out", str(staged / "cost.md"), env=env)
        # only the claims of experiments with bundles: one not yet run stays out until it is
        prsa("claims", "--skip-absent", "--out", str(staged / "claims.md"), env=env)
    return provenance


def regenerate() -> None:
    """Every table and figure of the reproduction, from the committed bundles alone."""
    with tempfile.TemporaryDirectory(prefix="prsa-reproduce-out-") as tmp:
        staged = Path(tmp)
        build(staged)
        for name in GENERATED:  # replace the old generated files only once all are made
            old = HERE / name
            if old.is_dir():
                shutil.rmtree(old)
            elif old.exists():
                old.unlink()
            if (staged / name).exists():
                shutil.move(str(staged / name), str(old))
    print(
        f"{time.strftime('%H:%M:%S')} regenerated {', '.join(GENERATED)} from "
        f"{len(list(BUNDLES.glob('*.zip')))} bundle(s)",
        flush=True,
    )


def dirty_files(root: Path = ROOT) -> list[str]:
    """Tracked files changed and untracked files not ignored (``git status --porcelain``)."""
    done = subprocess.run(
        ["git", "status", "--porcelain"], cwd=root, capture_output=True, text=True, check=False
    )
    if done.returncode != 0:
        raise SystemExit(f"{root} is not a git repository, so no release can be made from it: {done.stderr}")
    return [line[3:] for line in done.stdout.splitlines() if line.strip()]


def _files(folder: Path) -> set[Path]:
    return {p.relative_to(folder) for p in folder.rglob("*") if p.is_file()} if folder.is_dir() else set()


def differences(staged: Path, committed: Path = HERE) -> list[str]:
    """The generated files that differ between ``staged`` and the committed ones."""
    out = []
    for name in GENERATED:
        mine, theirs = staged / name, committed / name
        files = {p.relative_to(mine) for p in mine.rglob("*") if p.is_file()} if mine.is_dir() else set()
        files |= (
            {p.relative_to(theirs) for p in theirs.rglob("*") if p.is_file()} if theirs.is_dir() else set()
        )
        pairs = [(mine / f, theirs / f) for f in sorted(files)] if files else [(mine, theirs)]
        for a, b in pairs:
            if not (a.is_file() and b.is_file() and a.read_bytes() == b.read_bytes()):
                out.append(str(b.relative_to(ROOT)))
    return out


def release(tag: str, dry_run: bool) -> None:
    """Tag a release: a clean tree whose committed outputs are exactly what its bundles make,
    every table's runs from one clean commit."""
    dirty = dirty_files()
    if dirty:
        shown = ", ".join(dirty[:5]) + (f" and {len(dirty) - 5} more" if len(dirty) > 5 else "")
        raise SystemExit(
            f"refusing to make release {tag} from a dirty tree ({len(dirty)} file(s): {shown}). "
            "Fix: commit or remove them, then run this again."
        )
    with tempfile.TemporaryDirectory(prefix="prsa-release-") as tmp:
        provenance = build(Path(tmp))
        changed = differences(Path(tmp))
    if changed:
        raise SystemExit(
            f"refusing to make release {tag}: {len(changed)} committed output(s) differ from what the "
            f"bundles make ({', '.join(changed[:5])}). Fix: python docs/reproduction/reproduce.py "
            "regenerate, commit, and run this again."
        )
    commits = {c for p in provenance.values() for c in p["commits"]}  # type: ignore[attr-defined]
    unclean = [n for n, p in provenance.items() if not p["clean"]]
    if unclean or len(commits) != 1:
        raise SystemExit(
            f"refusing to make release {tag}: the runs of table(s) {', '.join(unclean) or '(all clean)'} "
            f"are not from one clean commit (commits: {', '.join(sorted(c[:7] for c in commits))}; "
            "see the provenance line under each table). Fix: retrain at one clean commit."
        )
    (commit,) = commits
    message = f"release {tag}: every table, figure and claim from the bundles of runs at {commit[:12]}"
    if dry_run:
        print(f"would tag {tag}: {message}")
        return
    subprocess.run(["git", "tag", "-a", tag, "-m", message], cwd=ROOT, check=True)
    print(f"tagged {tag}: {message}")


def commit(paths: list[Path], message: str) -> None:
    rels = [str(p.relative_to(ROOT)) for p in paths if p.exists()]
    subprocess.run(["git", "add", "-A", "--", *rels], cwd=ROOT, check=True)
    subprocess.run(["git", "commit", "-q", "-m", message, "--", *rels], cwd=ROOT, check=False)


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    exp = sub.add_parser("export")
    exp.add_argument("--commit", action="store_true")
    exp.add_argument("--watch", type=float, default=0.0, help="repeat every this many seconds")
    sub.add_parser("regenerate")
    rel = sub.add_parser("release", help="check that a clean tree reproduces itself, then tag it")
    rel.add_argument("--tag", required=True)
    rel.add_argument("--dry-run", action="store_true", help="check everything, tag nothing")
    args = parser.parse_args()
    if args.command == "regenerate":
        regenerate()
        return
    if args.command == "release":
        release(args.tag, args.dry_run)
        return
    BUNDLES.mkdir(parents=True, exist_ok=True)
    pending: list[Path] = []  # exported, not yet committed (a regeneration failed)
    while True:
        try:
            pending += [p for key in done_configurations() if (p := export(*key)) is not None]
            if pending:
                regenerate()
                if args.commit:
                    names = ", ".join(p.stem for p in pending)
                    commit(
                        [*pending, *(HERE / g for g in GENERATED)],
                        f"reproduction: bundle(s) {names}, regenerated",
                    )
                pending = []
        except SystemExit as exc:  # one failed command: say so, and try again on the next round
            if not args.watch:
                raise
            print(f"{time.strftime('%H:%M:%S')} {exc}", flush=True)
        if not args.watch:
            return
        time.sleep(args.watch)


if __name__ == "__main__":
    main()
