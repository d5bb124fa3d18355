"""YAML loading that remembers where every key and value came from.

PyYAML's ``safe_load`` forgets positions and silently keeps the last of two
duplicate keys. :func:`load_with_positions` composes the node tree with
:class:`PositionLoader` (a ``SafeLoader`` subclass), records the 1-based
line/column of every mapping key and value and every sequence item, keyed by
its path tuple (``("bench", "tubes", "exhaust_m")``, list items by index), and
reports duplicate keys instead of hiding them.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import re
from typing import Any

import yaml

Path_ = tuple  # a path into the document: tuple of str keys and int indices


@dataclass(frozen=True)
class Pos:
    """1-based position of a key (``key_*``) and of its value (``line``, ``col``).

    For the document root and for sequence items the key position equals the
    value position.
    """

    key_line: int
    key_col: int
    line: int
    col: int


@dataclass
class YamlDoc:
    """A parsed YAML document: plain data, positions by path, and problems found while parsing."""

    data: Any
    positions: dict[Path_, Pos] = field(default_factory=dict)
    #: ``(line, col, message)`` of duplicate keys and other structural problems.
    problems: list[tuple[int, int, str]] = field(default_factory=list)


class YamlSyntaxError(Exception):
    """The text is not valid YAML; ``line``/``col`` are 1-based."""

    def __init__(self, line: int, col: int, message: str):
        super().__init__(f"{line}:{col}: {message}")
        self.line, self.col, self.message = line, col, message


def _mark(node: yaml.Node) -> tuple[int, int]:
    return node.start_mark.line + 1, node.start_mark.column + 1


def _where(path: Path_) -> str:
    return "in " + ".".join(str(p) for p in path) if path else "at top level"


#: YAML 1.2 floats: PyYAML (YAML 1.1) reads ``1e-5`` and ``2E3`` as *strings*; a protocol means numbers.
_FLOAT_RE = re.compile(r"""^(?:
     [-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\.[0-9_]*
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.X)


class PositionLoader(yaml.SafeLoader):
    """``SafeLoader`` that records positions of keys and values and detects duplicate keys.

    It also reads YAML 1.2 floats without a dot (``1e-5``) as numbers. Use
    through :func:`load_with_positions` (or :func:`safe_load` for a bare
    value). After ``construct_positioned()`` the loader's ``positions`` and
    ``problems`` attributes hold the result.
    """

    def __init__(self, stream):
        super().__init__(stream)
        self.positions: dict[Path_, Pos] = {}
        self.problems: list[tuple[int, int, str]] = []

    # -- walking the node tree -------------------------------------------------
    def _record(self, node: yaml.Node, path: Path_, key_node: yaml.Node | None = None) -> None:
        line, col = _mark(node)
        kl, kc = _mark(key_node) if key_node is not None else (line, col)
        # later entries win, as they do in the constructed data (merge keys, duplicates)
        self.positions[path] = Pos(kl, kc, line, col)
        if isinstance(node, yaml.MappingNode):
            self._walk_mapping(node, path)
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                self._record(item, path + (i,))

    def _walk_mapping(self, node: yaml.MappingNode, path: Path_) -> None:
        seen: dict[Any, yaml.Node] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self._key_of(key_node)
            if key in seen:
                first_line, _ = _mark(seen[key])
                line, col = _mark(key_node)
                self.problems.append((
                    line, col,
                    f"duplicate key {key!r} {_where(path)} (first given on line {first_line}; "
                    f"YAML would silently keep only the last one)",
                ))
            else:
                seen[key] = key_node
        # resolve '<<' merge keys the way the constructor will, then record positions
        self.flatten_mapping(node)
        for key_node, value_node in node.value:
            key = self._key_of(key_node)
            self._record(value_node, path + (key,), key_node)

    def _key_of(self, key_node: yaml.Node) -> Any:
        if isinstance(key_node, yaml.ScalarNode):
            key = self.construct_object(key_node)
        else:
            key = f"<{key_node.id}>"
        try:
            hash(key)
        except TypeError:
            key = repr(key)
        return key

    def construct_positioned(self) -> YamlDoc:
        """Compose the single document, record positions, construct plain data."""
        node = self.get_single_node()
        if node is None:
            return YamlDoc(None, {}, [])
        self._record(node, ())
        data = self.construct_document(node)
        return YamlDoc(data, dict(self.positions), list(self.problems))


PositionLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag != "tag:yaml.org,2002:float"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
PositionLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_RE, list("-+0123456789."))


def safe_load(text: str) -> Any:
    """``yaml.safe_load`` with the YAML 1.2 float fix of :class:`PositionLoader` (for ``--set`` values).

    Examples
    --------
    >>> safe_load("1e-5"), safe_load("20"), safe_load("[1, 2]")
    (1e-05, 20, [1, 2])
    """
    return yaml.load(text, Loader=PositionLoader)


def load_with_positions(text: str) -> YamlDoc:
    """Parse ``text`` as one YAML document with positions.

    Raises
    ------
    YamlSyntaxError
        When the text is not valid (safe) YAML, at the position of the error.

    Examples
    --------
    >>> doc = load_with_positions("a:\\n  b: 1\\n")
    >>> doc.data, doc.positions[("a", "b")]
    ({'a': {'b': 1}}, Pos(key_line=2, key_col=3, line=2, col=6))
    """
    loader = PositionLoader(text)
    try:
        return loader.construct_positioned()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        parts = [p for p in (exc.context, exc.problem) if p]
        message = "YAML syntax error: " + ", ".join(parts) if parts else "YAML syntax error"
        if "'\\t'" in (exc.problem or ""):
            message += " (indent with spaces: YAML does not allow tabs)"
        if exc.context and exc.context_mark and exc.problem_mark and exc.context_mark.line != exc.problem_mark.line:
            message += f" (the construct starts on line {exc.context_mark.line + 1})"
        if mark is None:
            raise YamlSyntaxError(1, 1, message) from None
        raise YamlSyntaxError(mark.line + 1, mark.column + 1, message) from None
    except yaml.reader.ReaderError as exc:
        raise YamlSyntaxError(1, 1, f"cannot read the file as text: {exc.reason}") from None
    except yaml.YAMLError as exc:  # pragma: no cover - other PyYAML errors
        raise YamlSyntaxError(1, 1, f"YAML error: {exc}") from None
    finally:
        loader.dispose()
