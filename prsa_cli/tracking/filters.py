"""MLflow search-filter strings built from data, quoted so a value can never change the query.

MLflow's filter grammar (``mlflow.utils.search_utils``) takes a string value in single or
double quotes and strips the outer pair without unescaping anything inside; the SQL
tokenizer under it (sqlparse) only decides where the literal ends, and reads a backslash
before a quote as an escape. So a value reads back exactly when it is wrapped in a quote
character it does not contain and does not end in a backslash (which would escape the
closing quote). A value with both quote characters, or a trailing backslash, cannot be
written: it is refused with ``ValueError`` rather than sent as a different query.
``tests/tracking/test_bundle_filters.py`` checks this against MLflow's own parser.
"""

from __future__ import annotations


def mlflow_filter_value(text: str) -> str:
    """``text`` as a quoted MLflow filter value: ``'text'``, or ``"text"`` if it holds a ``'``."""
    if text.endswith("\\") or ("'" in text and '"' in text):
        raise ValueError(f"{text[:100]!r} cannot be quoted in an MLflow filter string")
    return f'"{text}"' if "'" in text else f"'{text}'"


def tag_equals(key: str, value: str) -> str:
    """The filter clause ``tags.`key` = 'value'``, quoted safely."""
    if "`" in key:
        raise ValueError(f"tag key {key[:100]!r} cannot be quoted in an MLflow filter string")
    return f"tags.`{key}` = {mlflow_filter_value(str(value))}"
