"""The house rules, read from the source: no import cycles, one home for every tag name.

The layer and size rules are in ``test_rules.py``."""

from __future__ import annotations

import re

from tests.architecture.imports import PACKAGE, cycles, import_graph, module_name


def test_cycles_finds_a_planted_cycle() -> None:
    """The detector itself: a two-module cycle and a three-module one, and an acyclic tail."""
    graph = {"a": {"b"}, "b": {"a", "c"}, "c": {"d"}, "d": {"e"}, "e": {"c"}, "f": {"a"}}
    assert sorted(cycles(graph)) == [["a", "b"], ["c", "d", "e"]]


def test_no_import_cycle_among_prsa_cli_modules() -> None:
    graph = import_graph()
    assert len(graph) > 80  # the whole package was read
    assert "prsa_cli.experiments.sweep.jobs" in graph["prsa_cli.experiments.sweep.backends"]
    assert cycles(graph) == []


def test_tag_names_are_defined_in_the_tracking_package_only() -> None:
    """A literal "prsa.<name>" tag key may appear only in prsa_cli/tracking/."""
    literal = re.compile(r"""["']prsa\.[a-z_]+(\.[a-z_]+)*["']""")
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        if module_name(path).startswith("prsa_cli.tracking"):
            continue
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if literal.search(line):
                offenders.append(f"{path.relative_to(PACKAGE.parent)}:{number}: {line.strip()}")
    assert offenders == []


def test_one_definition_of_a_complete_run() -> None:
    """`finished_run`/`is_finished` are gone: `tracking.runs.complete_training_run` is the one query."""
    defs = re.compile(r"^def (finished_run|is_finished|runs_of)\(", re.M)
    assert [p.name for p in PACKAGE.rglob("*.py") if defs.search(p.read_text())] == []
