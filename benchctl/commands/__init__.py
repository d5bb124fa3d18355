"""Further ``benchctl`` sub-commands, one module per command family.

Every module in this package that is imported by :func:`register_all` adds its
commands to :data:`benchctl.commands.common.app` with ``@app.command()``; adding a command
family needs no edit to ``cli.py``.
"""

from __future__ import annotations

import importlib
import pkgutil


def register_all() -> None:
    for m in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        importlib.import_module(f"{__name__}.{m.name}")
