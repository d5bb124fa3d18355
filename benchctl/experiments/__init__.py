"""Registry of experiment kinds.

Every submodule of this package that defines ``KIND`` (the value of the
protocol's ``experiment:`` key) and ``ProtocolModel`` (its pydantic model, a
subclass of :class:`benchctl.protocol.common.ProtocolBase`) is an experiment
kind. Modules are discovered with :mod:`pkgutil` on first use, so adding a kind
is adding one module here; nothing else needs editing.

Examples
--------
>>> from benchctl import experiments
>>> "positioning" in experiments.kinds()
True
>>> experiments.get("positioning").KIND
'positioning'
"""

from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType

_registry: dict[str, ModuleType] | None = None


def _discover() -> dict[str, ModuleType]:
    found: dict[str, ModuleType] = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        kind = getattr(module, "KIND", None)
        if kind is None or not hasattr(module, "ProtocolModel"):
            continue
        if kind in found:
            raise RuntimeError(
                f"experiment kind {kind!r} is defined twice: in {found[kind].__name__} and {module.__name__}"
            )
        found[kind] = module
    return found


def kinds() -> dict[str, ModuleType]:
    """All registered experiment kinds, ``KIND -> module``, sorted by kind."""
    global _registry
    if _registry is None:
        _registry = dict(sorted(_discover().items()))
    return dict(_registry)


def get(kind: str) -> ModuleType:
    """The module of experiment ``kind``.

    Parameters
    ----------
    kind : str
        The experiment kind (the ``experiment`` key of a protocol), e.g. ``"positioning"``.

    Returns
    -------
    types.ModuleType
        The module registered for it.

    Raises
    ------
    KeyError
        If no module defines that kind (the message lists the known kinds).
    """
    registry = kinds()
    try:
        return registry[kind]
    except KeyError:
        raise KeyError(f"unknown experiment kind {kind!r}; known kinds: {', '.join(registry) or 'none'}") from None
