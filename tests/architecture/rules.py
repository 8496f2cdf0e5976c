"""The house rules as functions of a package folder, so a test can plant a violation and see it caught.

Each rule returns its offenders as ``"path:line: what"`` strings (relative to the package's
parent); an empty list means the rule holds.
"""

from __future__ import annotations

import ast
from pathlib import Path

KERNEL_MODULES = ("_kernels.py", "_grid_kernels.py")  # numba kernels: one flat loop is the point
TRACKING_PACKAGE = "tracking"  # the only package that may know MLflow
RUN_STATUSES = frozenset({"RUNNING", "SCHEDULED", "FINISHED", "FAILED", "KILLED"})
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 60


def _modules(package: Path) -> list[Path]:
    return sorted(p for p in package.rglob("*.py") if "__pycache__" not in p.parts)


def _outside_tracking(package: Path, path: Path) -> bool:
    return path.relative_to(package).parts[0] != TRACKING_PACKAGE


def _where(package: Path, path: Path, line: int) -> str:
    return f"{path.relative_to(package.parent)}:{line}"


def mlflow_imports(package: Path) -> list[str]:
    """Every ``import mlflow`` / ``from mlflow... import`` outside the tracking package,
    at module level or inside a function."""
    out = []
    for path in _modules(package):
        if not _outside_tracking(package, path):
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            if isinstance(node, ast.Import | ast.ImportFrom) and any(
                n == "mlflow" or n.startswith("mlflow.") for n in names
            ):
                out.append(f"{_where(package, path, node.lineno)}: imports {', '.join(names)}")
    return out


def _docstring_nodes(tree: ast.AST) -> set[int]:
    """ids of the string constants that are docstrings (module, class, function)."""
    ids: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                ids.add(id(body[0].value))
    return ids


def status_literals(package: Path) -> list[str]:
    """Every string literal that is exactly an MLflow run status, outside the tracking package
    (docstrings excepted: prose may name a status)."""
    out = []
    for path in _modules(package):
        if not _outside_tracking(package, path):
            continue
        tree = ast.parse(path.read_text(), str(path))
        docs = _docstring_nodes(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and node.value in RUN_STATUSES and id(node) not in docs:
                out.append(f"{_where(package, path, node.lineno)}: {node.value!r}")
    return out


def long_modules(package: Path, limit: int = MAX_MODULE_LINES) -> list[str]:
    """Modules over ``limit`` lines, numba kernel modules excepted."""
    out = []
    for path in _modules(package):
        n = len(path.read_text().splitlines())
        if path.name not in KERNEL_MODULES and n > limit:
            out.append(f"{_where(package, path, 1)}: {n} lines")
    return out


def long_functions(package: Path, limit: int = MAX_FUNCTION_LINES) -> list[str]:
    """Functions over ``limit`` lines (first to last line, decorators excluded, docstring
    included: what a reader scrolls through), numba kernel modules excepted."""
    out = []
    for path in _modules(package):
        if path.name in KERNEL_MODULES:
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                assert node.end_lineno is not None
                n = node.end_lineno - node.lineno + 1
                if n > limit:
                    out.append(f"{_where(package, path, node.lineno)}: {node.name} ({n} lines)")
    return out
