"""Values put into MLflow search filters are quoted so that MLflow's own parser reads them back
exactly, and the rules a bundle is checked against are MLflow's own.

The oracle is MLflow itself: ``SearchUtils.parse_search_filter`` for the quoting, and
``mlflow.utils.validation`` for the key rules and limits.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from prsa_cli.tracking import bundle_checks as checks
from prsa_cli.tracking.filters import mlflow_filter_value, tag_equals

ALPHABET = ["a", "'", '"', "\\", " ", "`", "%", "\n", "=", ")", ",", "--", "/*", "é"]


def _parsed_value(literal: str) -> object:
    from mlflow.utils.search_utils import SearchUtils

    parse: Callable[[str], list[dict[str, object]]] = SearchUtils.parse_search_filter
    parsed = parse(f"tags.`k` = {literal} and tags.`j` = 'x'")
    assert len(parsed) == 2 and parsed[1]["value"] == "x"  # nothing leaked into the next clause
    return parsed[0]["value"]


def _texts() -> list[str]:
    """Every text of up to 3 symbols of ``ALPHABET``, and 500 seeded ones of 4 to 8."""
    rng = np.random.default_rng(7)
    short = ["".join(c) for n in range(1, 4) for c in itertools.product(ALPHABET, repeat=n)]
    return short + ["".join(rng.choice(ALPHABET, size=int(rng.integers(4, 9)))) for _ in range(500)]


def test_every_quotable_value_reads_back_exactly_and_the_rest_is_refused() -> None:
    quoted = refused = 0
    for text in _texts():
        try:
            literal = mlflow_filter_value(text)
        except ValueError:
            assert text.endswith("\\") or ("'" in text and '"' in text)
            refused += 1
            continue
        assert _parsed_value(literal) == text, (text, literal)
        quoted += 1
    assert quoted > 2_000 and refused > 300  # both branches really ran


def test_tag_equals_finds_a_value_with_a_quote_in_a_real_store(
    fresh_store: Callable[[Path], Path], tmp_path: Path
) -> None:
    from mlflow.tracking import MlflowClient

    from prsa_cli.tracking.store import tracking_uri

    fresh_store(tmp_path / "runs")
    client = MlflowClient(tracking_uri=tracking_uri())
    exp = client.get_experiment_by_name("table5")
    assert exp is not None
    found = client.search_runs([exp.experiment_id], filter_string=tag_equals("note", "it's here"))
    assert [r.data.tags["note"] for r in found] == ["it's here"]
    with pytest.raises(ValueError):
        tag_equals("a`b", "x")


def test_the_limits_are_mlflows() -> None:
    from mlflow.utils import validation as v

    assert checks.MAX_KEY_CHARS == v.MAX_ENTITY_KEY_LENGTH
    assert checks.MAX_PARAM_VALUE_CHARS == v.MAX_PARAM_VAL_LENGTH
    assert checks.MAX_TAG_VALUE_CHARS == v.MAX_TAG_VAL_LENGTH
    assert v.MAX_EXPERIMENT_NAME_LENGTH >= 64  # prsa's names are shorter than MLflow's limit


def _mlflow_refuses(key: str) -> bool:
    from mlflow.exceptions import MlflowException
    from mlflow.utils import validation as v

    checks_of_mlflow: list[Callable[..., object]] = [
        v._validate_param_name,
        v._validate_metric_name,
        v._validate_tag_name,
    ]
    try:
        for check in checks_of_mlflow:
            check(key)
        if len(key) > v.MAX_ENTITY_KEY_LENGTH:  # what _validate_length_limit refuses
            return True
    except MlflowException:
        return True
    return False


KEYS = ["ok", "a/b", "é", "x:y", " sp ", "", ".", "..", "../up", "/abs", "a//b", "trail/", "a/./b", "it's"]


def test_the_key_rule_agrees_with_mlflow_on_chosen_and_random_keys() -> None:
    rng = np.random.default_rng(32)
    chars = [*"az09_-./: '\"!`\\é\t", "..", "//"]
    keys = [*KEYS, "k" * 250, "k" * 251]
    keys += ["".join(rng.choice(chars, size=int(rng.integers(0, 8)))) for _ in range(3000)]
    for key in keys:
        assert (checks.mlflow_key_problem(key) is not None) == _mlflow_refuses(key), repr(key)


@pytest.mark.parametrize(
    ("name", "ok"),
    [("table5", True), ("a.b+c-d_e", True), ("x" * 64, True), ("x" * 65, False), (" ", False), ("", False),
     ("a/b", False), ("-a", False), ("é", False), ("a b", False)],
)  # fmt: skip
def test_experiment_names(name: str, ok: bool) -> None:
    assert (checks.experiment_name_problem(name) is None) == ok
