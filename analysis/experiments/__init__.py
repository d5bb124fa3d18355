"""Registry of experiment analyses.

Every submodule of this package that defines ``KIND`` (the protocol's
``experiment`` value) and ``analyse(run) -> dict`` is an experiment analysis.
Adding a kind means adding a module here; nothing else is edited.

Optional hooks a module may define (looked up by name, all optional):

``analyse_and_write(run)``
    Analyse and write ``results.json`` / ``trials.csv`` / figures.
``render_section(ctx)`` (or per format ``render_section_html`` / ``render_section_md``)
    The run's section in a report (see :mod:`analysis.report`); the generic
    section is used when absent.
"""

from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType

__all__ = ["get", "kinds", "modules", "analyse", "import_errors", "experiment_of"]

_registry: dict[str, ModuleType] | None = None
_errors: dict[str, str] = {}


def _discover() -> dict[str, ModuleType]:
    global _registry
    if _registry is not None:
        return _registry
    found: dict[str, ModuleType] = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        modname = f"{__name__}.{info.name}"
        try:
            mod = importlib.import_module(modname)
        except Exception as exc:  # a broken kind must not take the others down
            _errors[info.name] = f"{type(exc).__name__}: {exc}"
            continue
        kind = getattr(mod, "KIND", None)
        if isinstance(kind, str) and callable(getattr(mod, "analyse", None)):
            if kind in found:
                raise RuntimeError(f"experiment kind {kind!r} defined by both {found[kind].__name__} and {modname}")
            found[kind] = mod
    _registry = found
    return found


def modules() -> dict[str, ModuleType]:
    """``kind -> module`` for every discovered experiment analysis."""
    return dict(_discover())


def kinds() -> list[str]:
    """Sorted experiment kinds that have an analysis."""
    return sorted(_discover())


def import_errors() -> dict[str, str]:
    """Submodules that failed to import during discovery, with the error."""
    _discover()
    return dict(_errors)


def get(kind: str) -> ModuleType:
    """The analysis module for ``kind``.

    The module named after the kind (``analysis/experiments/<kind>.py``) is imported alone when it defines
    that ``KIND``; otherwise every submodule is discovered and searched.

    Parameters
    ----------
    kind : str
        Experiment kind (a module's ``KIND``, the protocol's ``experiment``).

    Returns
    -------
    module
        The submodule that defines that ``KIND``.

    Raises
    ------
    KeyError
        No module defines that ``KIND`` (the message lists the known kinds and
        any submodule that failed to import).
    """
    if _registry is None and kind.isidentifier() and not kind.startswith("_"):
        # the module named after its kind is imported alone: discovering every kind imports the system
        # identification (scipy.signal, ...) after every run, a second on the main job's path
        try:
            mod: ModuleType | None = importlib.import_module(f"{__name__}.{kind}")
        except Exception:  # not a module of that name, or a broken one: discovery records why
            mod = None
        if mod is not None and getattr(mod, "KIND", None) == kind and callable(getattr(mod, "analyse", None)):
            return mod
    reg = _discover()
    try:
        return reg[kind]
    except KeyError:
        msg = f"no analysis for experiment kind {kind!r}; known: {', '.join(sorted(reg)) or 'none'}"
        if _errors:
            msg += "; failed to import: " + "; ".join(f"{k} ({v})" for k, v in sorted(_errors.items()))
        raise KeyError(msg) from None


def experiment_of(manifest: dict) -> str | None:
    """The experiment kind a manifest records (``protocol.experiment``, else ``experiment``).

    Parameters
    ----------
    manifest : dict
        A run's ``manifest.json`` content.

    Returns
    -------
    str or None
        The kind, or None when the manifest names none (empty values count
        as none).
    """
    proto = manifest.get("protocol")
    if isinstance(proto, dict) and proto.get("experiment"):
        return str(proto["experiment"])
    exp = manifest.get("experiment")
    return str(exp) if exp else None


def analyse(run) -> dict:
    """Dispatch ``run`` (a ``RunData``) to its kind's ``analyse``.

    Parameters
    ----------
    run : analysis.runs.RunData
        The run; its ``manifest`` says the experiment kind.

    Returns
    -------
    dict
        What the kind's ``analyse(run)`` returns (``results``, ``figures``
        and, for most kinds, ``rows``).

    Raises
    ------
    KeyError
        The manifest names no experiment kind, or no analysis exists for it
        (see :func:`get`).
    """
    kind = experiment_of(run.manifest)
    if kind is None:
        raise KeyError("manifest names no experiment kind (protocol.experiment)")
    return get(kind).analyse(run)
