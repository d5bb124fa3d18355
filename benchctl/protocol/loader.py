"""Load a protocol file: YAML -> overrides -> the experiment's pydantic model, with located errors.

The loader reports *every* problem of a file at once, each at the ``file:line:col``
of the key or value the user has to change, in physical terms:

.. code-block:: text

    protocols/bad.yaml:4:15: bench.supply_bar: 7.0 bar gauge is above the 6 bar limit of the bench
    protocols/bad.yaml:9:3: unknown key 'tolerence_deg' in positioning (did you mean 'tolerance_deg'?)
    --set:1:1: --set trials.count=abc: expected an integer, got 'abc'

Steps: read the text; parse it with positions (:mod:`benchctl.protocol.yamlpos`,
which also catches duplicate keys); apply ``--set KEY=VALUE`` overrides; read
``experiment`` to pick the model from :mod:`benchctl.experiments`; validate
(strictly: YAML already types its values, so ``count: "10"`` or ``count: yes`` is
an error, not a silent conversion); map each pydantic error back to a position.
"""

from __future__ import annotations

import difflib
import os
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Literal, Mapping, Sequence, get_args, get_origin

from pydantic import BaseModel, ValidationError
from pydantic.fields import FieldInfo

from benchctl.protocol.common import Hint, ProtocolBase
from benchctl.protocol.errors import OVERRIDE_FILE, Problem, ProtocolError
from benchctl.protocol.yamlpos import MAX_DOCUMENT_CHARS, Pos, YamlSyntaxError, load_with_positions, safe_load

__all__ = ["LoadedProtocol", "load_protocol", "validate_files", "parse_override"]


@dataclass(frozen=True)
class LoadedProtocol:
    """A validated protocol.

    Attributes
    ----------
    model : ProtocolBase
        The experiment's ``ProtocolModel`` instance.
    data : dict
        The protocol as run, defaults filled in: ``model.model_dump(mode="json")``
        (what goes into ``manifest.json``).
    path : pathlib.Path
        The file it was loaded from.
    """

    model: ProtocolBase
    data: dict
    path: Path


# ============================================================================ public API


def load_protocol(path: str | os.PathLike, overrides: Sequence[str] = ()) -> LoadedProtocol:
    """Load, override and validate one protocol file.

    Parameters
    ----------
    path : path-like
        The YAML file.
    overrides : sequence of str
        ``KEY=VALUE`` strings as given to ``--set``: ``KEY`` is a dotted path into
        the protocol (``trials.count``), ``VALUE`` is parsed as
        YAML 1.2 (``20`` is an integer, ``[1, 2]`` a list, ``1e-5`` a float, ``yes`` text). Applied in order before
        validation; a key absent from the file is created.

    Returns
    -------
    LoadedProtocol

    Raises
    ------
    ProtocolError
        With every problem found, sorted by position; problems caused by an
        override have file ``"--set"`` and quote the override.
    """
    if isinstance(overrides, str):  # a single override passed bare
        overrides = [overrides]
    return _Loader(os.fspath(path), overrides).load()


def validate_files(paths: Iterable[str | os.PathLike]) -> list[Problem]:
    """Check protocol files without running anything (``benchctl validate``).

    Returns every problem of every file (empty list: all valid). A missing or
    unreadable file is a problem at its line 1.

    Parameters
    ----------
    paths : iterable of str or os.PathLike
        Protocol files, checked in order.

    Returns
    -------
    list of Problem
        The problems of all files, file after file.
    """
    problems: list[Problem] = []
    for p in paths:
        try:
            load_protocol(p)
        except ProtocolError as exc:
            problems.extend(exc.problems)
    return problems


class OverrideError(ValueError):
    """A ``--set`` string that cannot be applied."""


def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """Split ``KEY=VALUE`` into the dotted key's parts and the YAML-parsed value.

    Parameters
    ----------
    text : str
        One ``--set`` argument, ``KEY=VALUE``; the key is split at the first ``=`` and its parts are stripped.
        The value is read with :func:`benchctl.protocol.yamlpos.safe_load`.

    Returns
    -------
    parts : tuple of str
        The parts of the dotted key.
    value : Any
        The parsed value (None for an empty value).

    Raises
    ------
    OverrideError
        If there is no ``=``, the key or one of its parts is empty, or the value is not valid YAML.

    Examples
    --------
    >>> parse_override("trials.count=20")
    (('trials', 'count'), 20)
    >>> parse_override("bench.tubes.exhaust_m=5.0")
    (('bench', 'tubes', 'exhaust_m'), 5.0)
    """
    if "=" not in text:
        raise OverrideError("expected KEY=VALUE (for example --set trials.count=20), but there is no '='")
    key, _, raw = text.partition("=")
    key = key.strip()
    if not key:
        raise OverrideError("the key before '=' is empty; expected a dotted key such as trials.count")
    parts = tuple(part.strip() for part in key.split("."))
    if any(not part for part in parts):
        raise OverrideError(f"the dotted key {key!r} has an empty part; expected something like trials.count")
    try:
        value = safe_load(raw)
    except YamlSyntaxError as exc:
        raise OverrideError(f"the value {_short(raw)!r} is not valid YAML ({exc.message})") from None
    return parts, value


# ============================================================================ formatting helpers


def _dotted(path: Sequence[Any]) -> str:
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _where(path: Sequence[Any]) -> str:
    return f"in {_dotted(path)}" if path else "at top level"


#: Longest value echoed in a message [characters]; longer ones are cut and their length named.
MAX_ECHO_CHARS = 60


def _short(text: str, limit: int = MAX_ECHO_CHARS) -> str:
    """``text`` cut to ``limit`` characters, its length named (a message stays one readable line)."""
    return text if len(text) <= limit else f"{text[:limit]}...({len(text)} characters)"


def _short_override(text: str) -> str:
    """``KEY=VALUE`` of a ``--set`` as echoed in its messages: the key whole, a long value cut."""
    key, eq, raw = text.partition("=")
    return key + eq + _short(raw)


def _fmt_value(v: Any) -> str:
    """A value as the user wrote it, for ``got ...`` (abbreviated when long)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if v is None:
        return "null (an empty value)"
    if isinstance(v, dict):
        return "a mapping"
    if isinstance(v, (list, tuple)):
        return "a list"
    if isinstance(v, str):
        return repr(v) if len(v) <= MAX_ECHO_CHARS else repr(v[:MAX_ECHO_CHARS]) + f"...({len(v)} characters)"
    if isinstance(v, int) and abs(v) >= 10**15:  # a float() of it may overflow: cut the digits instead
        digits = str(v)
        return f"{digits[:7]}...({len(digits.lstrip('-'))} digits)" if len(digits) > 20 else digits
    return _short(repr(v))


def _fmt_number(v: Any) -> str:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return f"{v:g}"
    return str(v)


def _did_you_mean(word: str | None, choices: Iterable[str]) -> str | None:
    if word is None:
        return None
    choices = [str(c) for c in choices]
    lowered = {c.lower(): c for c in choices}
    if str(word).lower() in lowered:
        return lowered[str(word).lower()]
    match = difflib.get_close_matches(str(word), choices, n=1, cutoff=0.6)
    if match:
        return match[0]
    # a key written without its unit suffix: 'kp' -> 'kp_V_per_deg', 'timeout' -> 'timeout_s'
    prefixed = [c for c in choices if c.lower().startswith(str(word).lower() + "_")]
    return prefixed[0] if len(prefixed) == 1 else None


#: unit printed after numbers, from the field name's suffix (longest first)
_UNIT_SUFFIXES = (
    ("_V_s_per_deg", "V·s/deg"),
    ("_V_per_deg_s", "V/(deg·s)"),
    ("_V_per_deg", "V/deg"),
    ("_mNm", "mN·m"),
    ("_Nm", "N·m"),
    ("_mm", "mm"),
    ("_m", "m"),
    ("_bar", "bar"),
    ("_pa", "Pa"),
    ("_deg", "deg"),
    ("_hz", "Hz"),
    ("_Hz", "Hz"),
    ("_V", "V"),
    ("_s", "s"),
)


def _unit_from_name(name: Any) -> str:
    if not isinstance(name, str):
        return ""
    for suffix, unit in _UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return ""


# ============================================================================ type walking


@dataclass
class _Target:
    """Where a pydantic error points, in the data and in the models."""

    path: tuple  # path into the data (keys and list indices), for positions
    owner: type[BaseModel] | None  # model holding the last path part as a field (or lacking it)
    field: FieldInfo | None  # that field, if it exists
    tp: Any  # type expected at the path (Annotated/Optional stripped)
    hints: list[Hint]
    at_key: bool = False  # the error concerns the key itself (dict-key validation)


def _strip(tp: Any, hints: list[Hint]) -> tuple[Any, str | None]:
    """Strip Annotated and Optional layers, collecting Hints and a discriminator."""
    discriminator = None
    while True:
        if get_origin(tp) is typing.Annotated:
            base, *meta = get_args(tp)
            for m in meta:
                if isinstance(m, Hint):
                    hints.append(m)
                elif isinstance(m, FieldInfo):
                    hints.extend(x for x in m.metadata if isinstance(x, Hint))
                    if isinstance(m.discriminator, str):
                        discriminator = m.discriminator
            tp = base
            continue
        if get_origin(tp) in (typing.Union, types.UnionType):
            members = [a for a in get_args(tp) if a is not type(None)]
            if len(members) == 1:
                tp = members[0]
                continue
        return tp, discriminator


def _union_members(tp: Any) -> list[Any]:
    if get_origin(tp) in (typing.Union, types.UnionType):
        return [a for a in get_args(tp) if a is not type(None)]
    return [tp]


def _tag_of(member: Any, discriminator: str) -> Any:
    if isinstance(member, type) and issubclass(member, BaseModel):
        f = member.model_fields.get(discriminator)
        if f is not None:
            args = get_args(_strip(f.annotation, [])[0])
            return args[0] if args else f.default
    return None


def _model_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _walk(root: type[BaseModel], loc: Sequence[Any]) -> _Target:
    """Follow a pydantic error ``loc`` through the model types.

    Union tags in ``loc`` (discriminator values, member names) are consumed and
    do not appear in the returned data path.
    """
    tp: Any = root
    path: list[Any] = []
    owner: type[BaseModel] | None = None
    field: FieldInfo | None = None
    hints: list[Hint] = []
    discriminator: str | None = None
    at_key = False
    parts = list(loc)
    i = 0
    while i < len(parts):
        part = parts[i]
        tp, disc = _strip(tp, hints)
        discriminator = disc or discriminator
        members = _union_members(tp)
        if len(members) > 1 or discriminator:
            # this loc part is a union tag: pick the member it names
            chosen = None
            for m in members:
                if (discriminator and _tag_of(m, discriminator) == part) or _model_name(m) == part:
                    chosen = m
            tp = chosen if chosen is not None else Any
            discriminator = None
            i += 1
            continue
        if part == "[key]":
            at_key = True
            i += 1
            continue
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            owner = tp
            path.append(part)
            field = tp.model_fields.get(part) if isinstance(part, str) else None
            hints = []
            if field is None:
                tp = Any
            else:
                hints.extend(m for m in field.metadata if isinstance(m, Hint))
                discriminator = field.discriminator if isinstance(field.discriminator, str) else None
                tp = field.annotation
            i += 1
            continue
        origin = get_origin(tp)
        if origin in (list, tuple, set, frozenset, typing.Sequence):
            path.append(part)
            args = get_args(tp)
            tp = args[0] if args else Any
            i += 1
            continue
        if origin in (dict, typing.Mapping):
            path.append(part)
            key_tp, val_tp = (get_args(tp) + (Any, Any))[:2]
            if i + 1 < len(parts) and parts[i + 1] == "[key]":
                hints = []
                tp = key_tp
                at_key = True
                i += 2
            else:
                tp = val_tp
                i += 1
            continue
        path.append(part)
        tp = Any
        i += 1
    tp, _ = _strip(tp, hints)
    return _Target(tuple(path), owner, field, tp, hints, at_key)


def _field_names(model: type[BaseModel] | None) -> list[str]:
    return list(model.model_fields) if model is not None else []


def _unshared(v: Any) -> Any:
    """A copy in which no two paths share a container (an alias gives two paths one list; a ``--set`` on one
    must not change the other). Aliases are bounded by :data:`~benchctl.protocol.yamlpos.MAX_ALIAS_NODES`."""
    if isinstance(v, dict):
        return {k: _unshared(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_unshared(x) for x in v]
    return v


# ============================================================================ the loader


class _Loader:
    def __init__(self, file: str, overrides: Sequence[str]):
        self.file = file
        self.overrides = list(overrides)
        self.problems: list[Problem] = []
        self.positions: dict[tuple, Pos] = {}
        #: data path set by an override -> the override text
        self.overridden: dict[tuple, str] = {}

    # -- reporting ---------------------------------------------------------------
    def _at(self, line: int, col: int, message: str) -> None:
        self.problems.append(Problem(self.file, line, col, message))

    def _shorten(self, p: Problem) -> Problem:
        """One line, of a readable length, whatever was echoed into it."""
        message = " ".join(p.message.split())
        if len(message) > 8 * MAX_ECHO_CHARS:
            message = message[: 8 * MAX_ECHO_CHARS] + f"...({len(message)} characters)"
        return p if message == p.message else Problem(p.file, p.line, p.col, message)

    def _fail(self) -> ProtocolError:
        seen, unique = set(), []
        for p in sorted(map(self._shorten, self.problems), key=lambda p: (p.file == OVERRIDE_FILE, p.line, p.col)):
            if p not in seen:
                seen.add(p)
                unique.append(p)
        return ProtocolError(unique)

    def _override_of(self, path: tuple) -> str | None:
        """The ``--set`` that put the value at ``path`` there: one that set ``path`` or a section above it,
        or one that set a key below ``path`` when the file does not have ``path`` (the override created it)."""
        for opath, text in self.overridden.items():
            if path[: len(opath)] == opath:
                return text
        if path not in self.positions:
            for opath, text in self.overridden.items():
                if opath[: len(path)] == path:
                    return text
        return None

    def _position(self, path: tuple, *, at_key: bool) -> tuple[int, int]:
        pos = self.positions.get(path)
        if pos is not None:
            return (pos.key_line, pos.key_col) if at_key else (pos.line, pos.col)
        for k in range(len(path) - 1, -1, -1):
            pos = self.positions.get(path[:k])
            if pos is not None:
                return pos.key_line, pos.key_col
        return 1, 1

    def _report(
        self, path: tuple, message: str, *, at_key: bool = False, parent: bool = False, prefix_path: bool = True
    ) -> None:
        """Report ``message`` about ``path``.

        ``parent``: the problem is located at the mapping that holds ``path``
        (a missing key). ``prefix_path``: prepend ``dotted.path: `` to the message.
        """
        anchor = path[:-1] if parent else path
        override = self._override_of(anchor)
        if override is not None:
            okey = override.partition("=")[0].strip()
            if prefix_path and _dotted(path) != okey:
                message = f"{_dotted(path)}: {message}"
            self.problems.append(Problem(OVERRIDE_FILE, 1, 1, f"--set {_short_override(override)}: {message}"))
            return
        if prefix_path and path:
            message = f"{_dotted(path)}: {message}"
        if parent:
            line, col = self._position(anchor, at_key=True)
        else:
            line, col = self._position(path, at_key=at_key)
        self._at(line, col, message)

    # -- steps -----------------------------------------------------------------
    def load(self) -> LoadedProtocol:
        data = self._read()
        if data is None:
            raise self._fail()
        self._apply_overrides(data)
        model_cls = self._choose_model(data)
        model = self._validate(model_cls, data)
        if self.problems or model is None:
            raise self._fail()
        return LoadedProtocol(model=model, data=model.model_dump(mode="json"), path=Path(self.file))

    def _read(self) -> dict | None:
        try:
            with open(self.file, "rb") as fh:  # bounded: /dev/zero or a huge file is refused, not read forever
                raw = fh.read(4 * MAX_DOCUMENT_CHARS + 1)
        except FileNotFoundError:
            self._at(1, 1, "file not found")
            return None
        except IsADirectoryError:
            self._at(1, 1, "is a directory, not a protocol file")
            return None
        except OSError as exc:
            self._at(1, 1, f"cannot read the file: {exc.strerror or exc}")
            return None
        if len(raw) > 4 * MAX_DOCUMENT_CHARS:
            self._at(
                1,
                1,
                f"the file is larger than {4 * MAX_DOCUMENT_CHARS // 1_000_000} MB; a protocol is a few "
                f"kB of text (is this the right file?)",
            )
            return None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            line = raw[: exc.start].count(b"\n") + 1
            col = exc.start - (raw.rfind(b"\n", 0, exc.start) + 1) + 1
            self._at(line, col, f"the file is not UTF-8 text (byte 0x{raw[exc.start]:02x})")
            return None
        try:
            doc = load_with_positions(text)
        except YamlSyntaxError as exc:
            for line, col, message in exc.problems:
                self._at(line, col, message)
            return None
        self.positions = doc.positions
        for line, col, message in doc.problems:
            self._at(line, col, message)
        if doc.data is None:
            self._at(1, 1, "the file is empty; a protocol is a mapping with keys such as name:, experiment:, bench:")
            return None
        if not isinstance(doc.data, dict):
            line, col = self._position((), at_key=False)
            self._at(
                line,
                col,
                f"the top level of a protocol must be a mapping (name:, experiment:, bench:, ...), "
                f"got {_fmt_value(doc.data)}",
            )
            return None
        return _unshared(doc.data)

    def _apply_overrides(self, data: dict) -> None:
        for text in self.overrides:
            try:
                parts, value = parse_override(text)
                path = self._set(data, parts, value)
            except OverrideError as exc:
                self.problems.append(Problem(OVERRIDE_FILE, 1, 1, f"--set {_short_override(text)}: {exc}"))
                continue
            for opath in [p for p in self.overridden if p[: len(path)] == path]:
                del self.overridden[opath]
            self.overridden[path] = text

    @staticmethod
    def _set(data: dict, parts: tuple[str, ...], value: Any) -> tuple:
        cur: Any = data
        path: list[Any] = []
        for i, part in enumerate(parts):
            last = i == len(parts) - 1
            if isinstance(cur, dict):
                key: Any = part
                if last:
                    cur[key] = value
                elif not isinstance(cur.get(key), (dict, list)):
                    if cur.get(key) is not None:
                        raise OverrideError(
                            f"cannot set {'.'.join(parts)}: {_dotted(path + [key])} is not a mapping "
                            f"(it is {_fmt_value(cur[key])})"
                        )
                    cur[key] = {}
            elif isinstance(cur, list):
                if not part.lstrip("-").isdigit() or not -len(cur) <= int(part) < len(cur):
                    raise OverrideError(
                        f"cannot set {'.'.join(parts)}: {_dotted(path)} is a list of {len(cur)} items "
                        f"and {part!r} is not an index into it"
                    )
                key = int(part) % len(cur)
                if last:
                    cur[key] = value
            else:  # pragma: no cover - guarded above
                raise OverrideError(f"cannot set {'.'.join(parts)}: {_dotted(path)} is not a mapping")
            path.append(key)
            if not last:
                cur = cur[key]
        return tuple(path)

    def _choose_model(self, data: dict) -> type[ProtocolBase] | None:
        from benchctl import experiments

        try:
            registry = experiments.kinds()
        except Exception as exc:  # a broken experiment module must not become a traceback
            self._at(1, 1, f"cannot load the experiment kinds: {type(exc).__name__}: {exc}")
            return None
        known = ", ".join(repr(k) for k in registry)
        if "experiment" not in data:
            self._report(
                ("experiment",),
                f"missing required key 'experiment' at top level (one of: {known})",
                parent=True,
                prefix_path=False,
            )
            return None
        kind = data["experiment"]
        if not isinstance(kind, str) or kind not in registry:
            guess = _did_you_mean(kind, registry) if isinstance(kind, str) else None
            hint = f" (did you mean {guess!r}?)" if guess else ""
            self._report(("experiment",), f"unknown experiment kind {_fmt_value(kind)}{hint}; known kinds: {known}")
            return None
        return registry[kind].ProtocolModel

    def _validate(self, model_cls: type[ProtocolBase] | None, data: dict) -> ProtocolBase | None:
        # Without a known experiment, still check the sections every protocol shares.
        root = model_cls or ProtocolBase
        try:
            model = root.model_validate(data, strict=True)
            return model if model_cls is not None else None
        except ValidationError as exc:
            for err in exc.errors():
                if model_cls is None and (
                    (err["type"] == "extra_forbidden" and len(err["loc"]) == 1) or err["loc"][:1] == ("experiment",)
                ):
                    continue
                self._map_error(root, err)
        except Exception as exc:  # a bug in a validator must not become a traceback
            self._at(1, 1, f"internal error while validating: {type(exc).__name__}: {exc}")
        return None

    # -- pydantic error -> Problem ------------------------------------------------
    def _map_error(self, root: type[BaseModel], err: Mapping[str, Any]) -> None:
        etype: str = err["type"]
        ctx: dict = err.get("ctx") or {}
        value = err.get("input")
        target = _walk(root, err["loc"])
        path = target.path
        name = path[-1] if path else None

        if etype == "missing":
            desc = f": {target.field.description}" if target.field is not None and target.field.description else ""
            self._report(
                path, f"missing required key {name!r} {_where(path[:-1])}{desc}", parent=True, prefix_path=False
            )
            return
        if etype == "extra_forbidden":
            valid = _field_names(target.owner)
            guess = _did_you_mean(name, valid)
            tail = f" (did you mean {guess!r}?)" if guess else (f" (valid keys: {', '.join(valid)})" if valid else "")
            self._report(path, f"unknown key {name!r} {_where(path[:-1])}{tail}", at_key=True, prefix_path=False)
            return
        if etype == "invalid_key":
            self._report(
                path,
                f"key {_fmt_value(name)} {_where(path[:-1])} is not a name: keys must be text",
                at_key=True,
                prefix_path=False,
            )
            return
        if etype == "union_tag_not_found":
            disc = str(ctx.get("discriminator", "kind")).strip("'\"")
            tags = self._tags(target, disc)
            self._report(
                path + (disc,),
                f"missing required key {disc!r} {_where(path)} (one of: {tags})",
                parent=True,
                prefix_path=False,
            )
            return
        if etype == "union_tag_invalid":
            disc = str(ctx.get("discriminator", "kind")).strip("'\"")
            tag = ctx.get("tag")
            choices = [t for t in (_tag_of(m, disc) for m in _union_members(target.tp)) if t is not None]
            guess = _did_you_mean(tag, choices) if choices else None
            hint = f" (did you mean {guess!r}?)" if guess else ""
            what = f"{name} {disc}" if isinstance(name, str) else disc
            self._report(path + (disc,), f"unknown {what} {tag!r}{hint}; known: {self._tags(target, disc)}")
            return
        if etype == "cross_field":
            at = tuple(p for p in str(ctx.get("at", "")).split(".") if p)
            full = path + at
            message = str(ctx.get("message", err["msg"]))
            if not at:  # about the section as a whole: point at its key
                self._report(full, message, at_key=True)
            elif full in self.positions or self._override_of(full) is not None:
                self._report(full, message)
            else:  # the field was left at its default: point at the section
                self._report(full, f"{message} ({at[-1]} is not given, so its default applies)", parent=True)
            return
        message = self._describe(etype, err, ctx, value, target)
        if target.at_key and path:  # a bad mapping key: name the mapping, the message quotes the key
            self._report(
                path, f"{_dotted(path[:-1])}: {message}" if path[:-1] else message, at_key=True, prefix_path=False
            )
        else:
            self._report(path, message)

    def _tags(self, target: _Target, disc: str) -> str:
        tags = [t for t in (_tag_of(m, disc) for m in _union_members(target.tp)) if t is not None]
        return ", ".join(repr(t) for t in tags)

    def _describe(self, etype: str, err: Mapping[str, Any], ctx: Mapping[str, Any], value: Any, target: _Target) -> str:
        name = target.path[-1] if target.path else None
        got = _fmt_value(value)
        hint = next((h for h in target.hints), Hint())
        if etype in ("int_type", "int_parsing", "int_from_float"):
            return f"expected an integer, got {got}"
        if etype in ("float_type", "float_parsing"):
            return f"expected a number, got {got}"
        if etype == "finite_number":
            return f"expected a finite number, got {got}"
        if etype in ("string_type", "string_unicode"):
            return f"expected a string (text), got {got}"
        if etype in ("bool_type", "bool_parsing"):
            return f"expected true or false, got {got}"
        if etype in ("model_type", "model_attributes_type", "dict_type", "mapping_type"):
            return f"expected a mapping (indented 'key: value' lines), got {got}"
        if etype in ("list_type", "tuple_type", "set_type", "iterable_type"):
            return f"expected a list, got {got}"
        if etype == "literal_error":
            choices = list(get_args(target.tp)) if get_origin(target.tp) is Literal else []
            listed = ", ".join(repr(c) for c in choices) or str(ctx.get("expected", ""))
            guess = _did_you_mean(value, [str(c) for c in choices]) if isinstance(value, str) else None
            tail = f" (did you mean {guess!r}?)" if guess else ""
            return f"expected one of {listed}, got {got}{tail}"
        if etype in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
            return self._range_message(etype, ctx, value, name, hint)
        if etype in ("too_short", "too_long"):
            n = ctx.get("min_length" if etype == "too_short" else "max_length")
            actual = ctx.get("actual_length")
            word = "at least" if etype == "too_short" else "at most"
            return f"needs {word} {n} item{'s' if n != 1 else ''}, got {actual}"
        if etype in ("string_too_short", "string_too_long"):
            n = ctx.get("min_length" if etype == "string_too_short" else "max_length")
            if etype == "string_too_short":
                return f"{got} is too short: it must have at least {n} characters"
            return f"{got} is too long: it must have at most {n} characters"
        if etype == "string_pattern_mismatch":
            if hint.pattern:
                return f"{got}: {hint.pattern}"
            return f"{got} does not match the pattern {ctx.get('pattern')}"
        msg = str(err.get("msg", etype))
        for prefix in ("Value error, ", "Assertion failed, "):
            if msg.startswith(prefix):
                msg = msg[len(prefix) :]
        return msg

    @staticmethod
    def _range_message(etype: str, ctx: Mapping[str, Any], value: Any, name: Any, hint: Hint) -> str:
        unit = hint.unit if hint.unit is not None else _unit_from_name(name)
        limit = next((ctx[k] for k in ("gt", "ge", "lt", "le") if k in ctx), None)
        u = f" {unit}" if unit else ""
        v = _fmt_value(value)
        lim = _fmt_number(limit)
        above = etype in ("less_than", "less_than_equal")
        template = hint.above if above else hint.below
        if template:
            return template.format(value=v, unit=unit, limit=lim)
        if hint.range:
            return f"{v}{u}: {hint.range}"
        return {
            "greater_than": f"{v}{u} is too small: it must be greater than {lim}{u}",
            "greater_than_equal": f"{v}{u} is below the minimum of {lim}{u}",
            "less_than": f"{v}{u} is too large: it must be less than {lim}{u}",
            "less_than_equal": f"{v}{u} is above the maximum of {lim}{u}",
        }[etype]
