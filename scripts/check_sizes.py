"""List files over 600 lines and functions over 80 lines in the package.

A compiled kernel (a function decorated with numba's ``njit``/``jit``) may run longer when a
comment on the line above its decorator starts with ``# kernel length:`` and says why.

    python scripts/check_sizes.py            # exit 1 when anything is over
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

MAX_FILE_LINES = 600
MAX_FUNCTION_LINES = 80
KERNEL_DECORATORS = {"njit", "jit", "vectorize", "guvectorize"}


def _decorator_name(node: ast.expr) -> str:
    if isinstance(node, ast.Call):
        node = node.func
    if isinstance(node, ast.Attribute):
        return node.attr
    if isinstance(node, ast.Name):
        return node.id
    return ""


def _justified_kernel(node: ast.FunctionDef, lines: list[str]) -> bool:
    if not any(_decorator_name(d) in KERNEL_DECORATORS for d in node.decorator_list):
        return False
    first = min([d.lineno for d in node.decorator_list] + [node.lineno])
    above = lines[first - 2].strip() if first >= 2 else ""
    return above.startswith("# kernel length:")


def oversized(root: Path) -> list[str]:
    """Every file and function of ``root`` over the limits, as readable lines."""
    problems: list[str] = []
    for path in sorted(root.rglob("*.py")):
        text = path.read_text()
        lines = text.splitlines()
        if len(lines) > MAX_FILE_LINES:
            problems.append(f"{path}: {len(lines)} lines (at most {MAX_FILE_LINES})")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES and not _justified_kernel(node, lines):
                    problems.append(
                        f"{path}:{node.lineno}: {node.name} is {length} lines "
                        f"(at most {MAX_FUNCTION_LINES})"
                    )
    return problems


def main(argv: list[str] | None = None) -> int:
    roots = [Path(p) for p in (argv or sys.argv[1:])] or [Path(__file__).parents[1] / "dpf_gym"]
    problems = [p for root in roots for p in oversized(root)]
    print("\n".join(problems) if problems else "sizes: every file and function within limits")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
