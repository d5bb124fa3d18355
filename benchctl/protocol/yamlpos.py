"""YAML loading that remembers where every key and value came from.

PyYAML's ``safe_load`` forgets positions and silently keeps the last of two
duplicate keys. :func:`load_with_positions` composes the node tree with
:class:`PositionLoader` (a ``SafeLoader`` subclass), records the 1-based
line/column of every mapping key and value and every sequence item, keyed by
its path tuple (``("bench", "tubes", "exhaust_m")``, list items by index), and
reports duplicate keys instead of hiding them.

The loader is a safe one with limits, so that no text makes it crash or hang:

* only the YAML 1.2 core schema: ``true``/``false``, decimal, ``0o`` and ``0x``
  integers, floats, ``null``; ``yes``, ``on``, ``1:30``, ``0777`` or
  ``2024-01-01`` stay text (YAML 1.1 would read a boolean, 90, 511 or a date);
* explicit tags only where they are standard: ``!!str``, ``!!int``,
  ``!!float``, ``!!bool``, ``!!null`` on scalars, ``!!map`` and ``!!seq`` on
  collections; the value of a tagged scalar must be of its tag's form
  (``!!int abc`` is an error at its position, not a ``ValueError``);
* control characters (NUL, BEL, ESC, ...) are reported at their line and column;
* at most :data:`MAX_DOCUMENT_CHARS` characters, :data:`MAX_DEPTH` nested
  collections and :data:`MAX_ALIAS_NODES` nodes added by expanding aliases
  (an "alias bomb" of nine levels of nine aliases expands to 9**9 nodes);
  a recursive alias (``a: &a [*a]``) is refused;
* positions are recorded once per node of the text, never for the paths an
  alias expands to: a value reached through an alias is located at the alias.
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


#: Longest protocol text accepted [characters]; the protocols in ``protocols/`` are 1-4 kB.
MAX_DOCUMENT_CHARS = 1_000_000
#: Deepest nesting of mappings and lists accepted; a protocol nests at most 5 levels.
MAX_DEPTH = 32
#: Most nodes that expanding aliases may add to a document (a protocol has a few hundred nodes in all).
MAX_ALIAS_NODES = 10_000

#: The explicit tags a protocol may use, by node kind.
ALLOWED_TAGS = {
    "scalar": {"tag:yaml.org,2002:" + t for t in ("str", "int", "float", "bool", "null")},
    "mapping": {"tag:yaml.org,2002:map"},
    "sequence": {"tag:yaml.org,2002:seq"},
}
_MERGE_TAG = "tag:yaml.org,2002:merge"

#: Characters YAML does not allow in a stream (the complement of its printable set).
_NON_PRINTABLE = re.compile("[^\x09\x0a\x0d\x20-\x7e\x85\xa0-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")
_CONTROL_NAMES = {0x00: "NUL", 0x07: "BEL", 0x08: "BS", 0x0B: "VT", 0x0C: "FF", 0x1B: "ESC", 0x7F: "DEL"}
#: Control characters reported one by one; the rest are counted.
_MAX_CONTROL_REPORTS = 10


class YamlSyntaxError(Exception):
    """The text is not valid (or not acceptable) YAML; ``line``/``col`` are 1-based.

    ``problems`` lists every ``(line, col, message)`` found (control characters
    are all reported at once); ``line``, ``col`` and ``message`` are the first.
    """

    def __init__(self, line: int, col: int, message: str, problems: list[tuple[int, int, str]] | None = None):
        super().__init__(f"{line}:{col}: {message}")
        self.line, self.col, self.message = line, col, message
        self.problems = problems or [(line, col, message)]


def _short(text: str, limit: int = 40) -> str:
    """``text`` cut to ``limit`` characters with its length named (for values echoed in messages)."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def _line_col(text: str, index: int) -> tuple[int, int]:
    line = text.count("\n", 0, index) + 1
    return line, index - (text.rfind("\n", 0, index) + 1) + 1


def _control_characters(text: str) -> list[tuple[int, int, str]]:
    """Every character YAML forbids, at its 1-based line and column."""
    found = []
    matches = list(_NON_PRINTABLE.finditer(text))
    for m in matches[:_MAX_CONTROL_REPORTS]:
        code = ord(m.group())
        name = _CONTROL_NAMES.get(code)
        what = f"control character U+{code:04X}" + (f" ({name})" if name else "")
        line, col = _line_col(text, m.start())
        found.append((line, col, f"{what} is not allowed in YAML text; remove it"))
    if len(matches) > _MAX_CONTROL_REPORTS:
        line, col = _line_col(text, matches[_MAX_CONTROL_REPORTS].start())
        found.append(
            (line, col, f"and {len(matches) - _MAX_CONTROL_REPORTS} more control characters (is this a text file?)")
        )
    return found


def _marked_error(node_or_mark, message: str) -> yaml.MarkedYAMLError:
    mark = getattr(node_or_mark, "start_mark", node_or_mark)
    return yaml.constructor.ConstructorError(None, None, message, mark)


def _mark(node: yaml.Node) -> tuple[int, int]:
    return node.start_mark.line + 1, node.start_mark.column + 1


def _where(path: Path_) -> str:
    return "in " + ".".join(str(p) for p in path) if path else "at top level"


#: YAML 1.2 core-schema floats: PyYAML (YAML 1.1) reads ``1e-5`` and ``2E3`` as *strings*; a protocol means numbers.
_FLOAT_RE = re.compile(
    r"""^(?:
     [-+]?(?:[0-9]+)\.[0-9]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9]+)(?:[eE][-+]?[0-9]+)
    |[-+]?\.[0-9]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
#: YAML 1.2 core-schema integers (no YAML 1.1 ``0777`` octal, ``0b1`` binary or ``1:30`` base 60).
_INT_RE = re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$")
_BOOL_RE = re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$")
_NULL_RE = re.compile(r"^(?:~|null|Null|NULL|)$")


class PositionLoader(yaml.SafeLoader):
    """``SafeLoader`` that records positions of keys and values and detects duplicate keys.

    It reads the YAML 1.2 core schema (``1e-5`` is a number, ``yes`` is text)
    and enforces the limits of this module. Use through
    :func:`load_with_positions` (or :func:`safe_load` for a bare value). After
    ``construct_positioned()`` the loader's ``positions`` and ``problems``
    attributes hold the result.
    """

    def __init__(self, stream):
        super().__init__(stream)
        self.positions: dict[Path_, Pos] = {}
        self.problems: list[tuple[int, int, str]] = []
        self._depth = 0
        self._open_anchors: set[str] = set()
        #: (id(parent node), index or id(key node)) -> mark of the alias that put the child there
        self._alias_marks: dict[tuple[int, Any], yaml.Mark] = {}
        self._walked: set[int] = set()

    # -- composing, with limits --------------------------------------------------
    def compose_node(self, parent, index):
        """Compose a node as ``SafeLoader`` does, refusing recursive aliases and nesting deeper than :data:`MAX_DEPTH`.

        Parameters
        ----------
        parent : yaml.Node or None
            The collection node the new node goes into (None for the document root).
        index : int, yaml.Node or None
            Its position there: the item index in a sequence, the key node in a mapping.

        Returns
        -------
        yaml.Node
            The composed node. For an alias, the mark of the alias is remembered so that the position of the
            value is reported at the alias.

        Raises
        ------
        yaml.constructor.ConstructorError
            On an alias inside the collection its anchor names, or on nesting deeper than :data:`MAX_DEPTH`.
        """
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            if event.anchor in self._open_anchors:
                raise _marked_error(
                    event.start_mark,
                    f"recursive alias *{_short(event.anchor)}: it refers to the "
                    f"mapping or list that contains it, which would never end",
                )
            node = super().compose_node(parent, index)
            key = index if isinstance(index, int) or index is None else id(index)
            self._alias_marks[(id(parent), key)] = event.start_mark
            return node
        event = self.peek_event()
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise _marked_error(
                event.start_mark, f"nested more than {MAX_DEPTH} levels deep (a protocol needs at most a handful)"
            )
        anchor = getattr(event, "anchor", None)
        if anchor is not None:
            self._open_anchors.add(anchor)
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1
            if anchor is not None:
                self._open_anchors.discard(anchor)

    @staticmethod
    def _check_alias_expansion(root: yaml.Node) -> None:
        """Refuse a document whose aliases expand to more than :data:`MAX_ALIAS_NODES` extra nodes."""
        memo: dict[int, int] = {}

        def size(node: yaml.Node) -> int:
            known = memo.get(id(node))
            if known is not None:
                return known
            memo[id(node)] = 1  # provisional (recursion is refused while composing)
            if isinstance(node, yaml.MappingNode):
                n = 1 + sum(size(k) + size(v) for k, v in node.value)
            elif isinstance(node, yaml.SequenceNode):
                n = 1 + sum(size(c) for c in node.value)
            else:
                n = 1
            memo[id(node)] = n
            return n

        added = size(root) - len(memo)
        if added > MAX_ALIAS_NODES:
            raise _marked_error(
                root,
                f"the aliases (*name) of this document expand to {added:.3g} more values "
                f"than it spells out; at most {MAX_ALIAS_NODES} are accepted (an alias bomb?)",
            )

    def _check_tag(self, node: yaml.Node) -> None:
        kind = node.id
        if node.tag == _MERGE_TAG and kind == "scalar":
            return
        if node.tag not in ALLOWED_TAGS[kind]:
            tag = node.tag.replace("tag:yaml.org,2002:", "!!")
            allowed = ", ".join(t.replace("tag:yaml.org,2002:", "!!") for t in sorted(ALLOWED_TAGS[kind]))
            raise _marked_error(
                node, f"tag {_short(tag)} is not allowed on a {kind} in a protocol (allowed: {allowed})"
            )

    # -- walking the node tree -------------------------------------------------
    def _record(
        self, node: yaml.Node, path: Path_, key_node: yaml.Node | None = None, alias_mark: yaml.Mark | None = None
    ) -> None:
        if alias_mark is not None:
            line, col = alias_mark.line + 1, alias_mark.column + 1
        else:
            line, col = _mark(node)
        kl, kc = _mark(key_node) if key_node is not None else (line, col)
        # later entries win, as they do in the constructed data (merge keys, duplicates)
        self.positions[path] = Pos(kl, kc, line, col)
        if id(node) in self._walked:  # reached again through an alias: located at the alias, not expanded
            return
        self._walked.add(id(node))
        self._check_tag(node)
        if isinstance(node, yaml.MappingNode):
            self._walk_mapping(node, path)
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                self._record(item, path + (i,), alias_mark=self._alias_marks.get((id(node), i)))

    def _walk_mapping(self, node: yaml.MappingNode, path: Path_) -> None:
        seen: dict[Any, yaml.Node] = {}
        for key_node, _ in node.value:
            if key_node.tag == _MERGE_TAG:
                continue
            key = self._key_of(key_node)
            if key in seen:
                first_line, _ = _mark(seen[key])
                line, col = _mark(key_node)
                self.problems.append(
                    (
                        line,
                        col,
                        f"duplicate key {_short(repr(key))} {_where(path)} (first given on line {first_line}; "
                        f"YAML would silently keep only the last one)",
                    )
                )
            else:
                seen[key] = key_node
        # resolve '<<' merge keys the way the constructor will, then record positions
        self.flatten_mapping(node)
        for key_node, value_node in node.value:
            key = self._key_of(key_node)
            self._record(
                value_node, path + (key,), key_node, alias_mark=self._alias_marks.get((id(node), id(key_node)))
            )

    def _key_of(self, key_node: yaml.Node) -> Any:
        if isinstance(key_node, yaml.ScalarNode):
            self._check_tag(key_node)
            key = self.construct_object(key_node)
        else:
            key = f"<{key_node.id}>"
        try:
            hash(key)
        except TypeError:
            key = repr(key)
        return key

    def construct_positioned(self) -> YamlDoc:
        """Compose the single document, check its limits and tags, record positions, construct plain data."""
        node = self.get_single_node()
        if node is None:
            return YamlDoc(None, {}, [])
        self._check_alias_expansion(node)
        self._record(node, ())
        data = self.construct_document(node)
        return YamlDoc(data, dict(self.positions), list(self.problems))

    # -- YAML 1.2 core-schema scalars ---------------------------------------------
    def construct_yaml_int(self, node):
        """An ``!!int`` scalar: decimal (optional sign), ``0o`` octal or ``0x`` hexadecimal.

        Parameters
        ----------
        node : yaml.ScalarNode
            The scalar node.

        Returns
        -------
        int
            Its value.

        Raises
        ------
        yaml.constructor.ConstructorError
            If the text is not such an integer or has more digits than Python converts.
        """
        value = self.construct_scalar(node)
        if not _INT_RE.match(value):
            raise _marked_error(node, f"{_short(repr(value))} is not an integer (decimal, 0o octal or 0x hex)")
        sign, digits = (-1, value[1:]) if value[:1] == "-" else (1, value.lstrip("+"))
        base = 16 if digits.startswith("0x") else 8 if digits.startswith("0o") else 10
        try:
            return sign * int(digits[2:] if base != 10 else digits, base)
        except ValueError:  # more digits than Python converts (4300)
            raise _marked_error(node, f"the integer {_short(value)} has too many digits") from None

    def construct_yaml_float(self, node):
        """An ``!!float`` scalar (YAML 1.2 core schema, including ``.inf``, ``-.inf``, ``.nan`` and decimal integers).

        Parameters
        ----------
        node : yaml.ScalarNode
            The scalar node.

        Returns
        -------
        float
            Its value.

        Raises
        ------
        yaml.constructor.ConstructorError
            If the text is not a number.
        """
        value = self.construct_scalar(node)
        if not (_FLOAT_RE.match(value) or _INT_RE.match(value) and "o" not in value and "x" not in value):
            raise _marked_error(node, f"{_short(repr(value))} is not a number")
        low = value.lower()
        if low.endswith(".inf"):
            return float("-inf") if low.startswith("-") else float("inf")
        if low == ".nan":
            return float("nan")
        return float(value)

    def construct_yaml_bool(self, node):
        """A ``!!bool`` scalar: ``true``/``True``/``TRUE`` or ``false``/``False``/``FALSE``.

        Parameters
        ----------
        node : yaml.ScalarNode
            The scalar node.

        Returns
        -------
        bool
            Its value.

        Raises
        ------
        yaml.constructor.ConstructorError
            If the text is not one of those spellings.
        """
        value = self.construct_scalar(node)
        if not _BOOL_RE.match(value):
            raise _marked_error(node, f"{_short(repr(value))} is not true or false")
        return value.lower() == "true"

    def construct_yaml_null(self, node):
        """A ``!!null`` scalar: ``~``, ``null``/``Null``/``NULL`` or empty.

        Parameters
        ----------
        node : yaml.ScalarNode
            The scalar node.

        Returns
        -------
        None

        Raises
        ------
        yaml.constructor.ConstructorError
            If the text is not one of those spellings.
        """
        value = self.construct_scalar(node)
        if not _NULL_RE.match(value):
            raise _marked_error(node, f"{_short(repr(value))} is not null (~, null or nothing)")
        return None


# Only the YAML 1.2 core schema resolves plain scalars; only the standard scalar and collection tags construct.
PositionLoader.yaml_implicit_resolvers = {}
for _tag, _regexp, _first in (
    ("tag:yaml.org,2002:bool", _BOOL_RE, list("tTfF")),
    ("tag:yaml.org,2002:int", _INT_RE, list("-+0123456789")),
    ("tag:yaml.org,2002:float", _FLOAT_RE, list("-+0123456789.")),
    ("tag:yaml.org,2002:merge", re.compile(r"^(?:<<)$"), ["<"]),
    ("tag:yaml.org,2002:null", _NULL_RE, ["~", "n", "N", ""]),
):
    PositionLoader.add_implicit_resolver(_tag, _regexp, _first)
PositionLoader.yaml_constructors = {
    tag: constructor
    for tag, constructor in yaml.SafeLoader.yaml_constructors.items()
    if tag is None or tag in ALLOWED_TAGS["scalar"] | ALLOWED_TAGS["mapping"] | ALLOWED_TAGS["sequence"]
}
for _name in ("int", "float", "bool", "null"):
    PositionLoader.add_constructor(f"tag:yaml.org,2002:{_name}", getattr(PositionLoader, f"construct_yaml_{_name}"))


def safe_load(text: str) -> Any:
    """One YAML value with the schema and limits of :class:`PositionLoader` (for ``--set`` values).

    Raises :class:`YamlSyntaxError` like :func:`load_with_positions`.

    Parameters
    ----------
    text : str
        The YAML text of one value.

    Returns
    -------
    Any
        The constructed value (None for an empty text).

    Examples
    --------
    >>> safe_load("1e-5"), safe_load("20"), safe_load("[1, 2]"), safe_load("yes")
    (1e-05, 20, [1, 2], 'yes')
    """
    return load_with_positions(text).data


def load_with_positions(text: str) -> YamlDoc:
    """Parse ``text`` as one YAML document with positions.

    Parameters
    ----------
    text : str
        The YAML text, at most :data:`MAX_DOCUMENT_CHARS` characters.

    Returns
    -------
    YamlDoc
        The constructed data, the position of every key and value by path (1-based lines and columns),
        and the duplicate-key problems found.

    Raises
    ------
    YamlSyntaxError
        When the text is not valid (safe) YAML, breaks a limit of this module
        or holds control characters, at the position of the (first) problem.

    Examples
    --------
    >>> doc = load_with_positions("a:\\n  b: 1\\n")
    >>> doc.data, doc.positions[("a", "b")]
    ({'a': {'b': 1}}, Pos(key_line=2, key_col=3, line=2, col=6))
    """
    if len(text) > MAX_DOCUMENT_CHARS:
        raise YamlSyntaxError(
            1,
            1,
            f"the text has {len(text)} characters; at most {MAX_DOCUMENT_CHARS} are "
            f"accepted (a protocol is a few thousand)",
        )
    control = _control_characters(text)
    if control:
        raise YamlSyntaxError(*control[0], problems=control)
    loader = PositionLoader(text)
    try:
        return loader.construct_positioned()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        parts = [p for p in (exc.context, exc.problem) if p]
        if isinstance(exc, yaml.constructor.ConstructorError) and exc.problem and not exc.context:
            message = exc.problem  # one of this module's own checks: already a sentence
        else:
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
        raise YamlSyntaxError(1, 1, f"YAML error: {_short(str(exc), 200)}") from None
    except (RecursionError, MemoryError) as exc:  # pragma: no cover - the limits above come first
        raise YamlSyntaxError(
            1, 1, f"the document is too large or too deeply nested to read ({type(exc).__name__})"
        ) from None
    finally:
        loader.dispose()
