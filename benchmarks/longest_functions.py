"""The longest functions of prsa_cli, by source lines (AST), numba kernels marked.

    python benchmarks/longest_functions.py            # the 10 longest
    python benchmarks/longest_functions.py --top 25 --json

A function's length is its last line minus its first (decorators excluded) plus one, so
docstrings and comments count: it is the length a reader scrolls through.
"""

from __future__ import annotations

import argparse
import ast
import json
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "prsa_cli"
KERNEL_MODULES = ("_kernels.py", "_grid_kernels.py")  # numba kernels: one flat loop is the point


def functions(package: Path = PACKAGE) -> list[dict[str, object]]:
    rows: list[dict[str, object]] = []
    for path in sorted(package.rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        stack: list[tuple[ast.AST, str]] = [(tree, "")]
        while stack:
            node, prefix = stack.pop()
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                    name = f"{prefix}{child.name}"
                    if not isinstance(child, ast.ClassDef):
                        assert child.end_lineno is not None
                        rows.append(
                            {
                                "function": name,
                                "file": str(path.relative_to(package.parent)),
                                "line": child.lineno,
                                "lines": child.end_lineno - child.lineno + 1,
                                "kernel": path.name in KERNEL_MODULES,
                            }
                        )
                    stack.append((child, f"{name}."))
    return sorted(rows, key=lambda r: -int(r["lines"]))  # type: ignore[call-overload]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--top", type=int, default=10)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = functions()[: args.top]
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    for r in rows:
        mark = "  (numba kernel)" if r["kernel"] else ""
        print(f"{r['lines']:5d}  {r['file']}:{r['line']}  {r['function']}{mark}")


if __name__ == "__main__":
    main()
