"""How the gateway starts a module of its own as a child process (the log writer, the live view,
the figures, the stand-in devices of ``hil run --sim``).

``python -m MODULE`` puts the working directory first on ``sys.path``, so a run started beside
another checkout (or in any directory holding a ``hil``) had its children import that code
instead of the caller's. The child is started with ``-P`` (the working directory left off) and
this package's root first on ``PYTHONPATH``: the caller's own code, installed or not.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE_ROOT = str(Path(__file__).resolve().parents[2])
"""The directory holding this copy of the packages (hil, drivers, sim)."""


def module_command(module: str, *arguments: str) -> tuple[list[str], dict[str, str]]:
    """The argv and environment that run ``python -m module arguments`` on this interpreter with
    this copy of the package's code (see the module docstring)."""
    environment = dict(os.environ, PYTHONPATH=os.pathsep.join(
        path for path in (PACKAGE_ROOT, os.environ.get("PYTHONPATH")) if path))
    return [sys.executable, "-P", "-m", module, *arguments], environment
