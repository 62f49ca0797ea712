"""The package's architecture: its import layers and the size of its files and functions.

The layers (each imports only the layers below it, function-level imports included) and the
rule of no import cycles between the modules of a package are import-linter contracts in
``pyproject.toml``; the limits on file and function length are those of
``scripts/check_sizes.py``. A break of either names the module, file or function to fix.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "dpf_gym"

#: import-linter in a fresh interpreter, on this checkout's package, with no cache left behind
_LINT = (
    "import sys\n"
    "from importlinter.cli import lint_imports\n"
    "sys.exit(lint_imports(config_filename=sys.argv[1], no_cache=True, no_logo=True))\n"
)


def _broken_part(report: str) -> str:
    """The report from its list of broken contracts on (the whole report if it has none)."""
    start = report.find("Broken contracts")
    return report[start:] if start >= 0 else report


def test_every_import_contract_is_kept():
    pytest.importorskip("importlinter")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    result = subprocess.run(
        [sys.executable, "-c", _LINT, str(ROOT / "pyproject.toml")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    report = result.stdout + result.stderr
    assert result.returncode == 0, "import-linter: broken contracts\n" + _broken_part(report)


def _check_sizes():
    spec = importlib.util.spec_from_file_location(
        "check_sizes", ROOT / "scripts" / "check_sizes.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_no_file_or_function_over_the_size_limits():
    problems = _check_sizes().oversized(PACKAGE)
    assert not problems, "over the size limits:\n" + "\n".join(problems)
