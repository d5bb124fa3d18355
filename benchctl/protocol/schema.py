"""Draft-07 JSON Schema of all protocol kinds, for editors (yaml-language-server) and CI.

Pydantic emits draft 2020-12 (``$defs``, ``$ref`` with sibling keywords, the
OpenAPI ``discriminator``). Editors and many validators still speak draft-07,
so :func:`json_schema` converts:

* ``$defs`` -> ``definitions`` and every ``$ref`` rewritten;
* ``{"$ref": X, "description": ...}`` -> ``{"allOf": [{"$ref": X}], "description": ...}``
  (in draft-07 keywords beside ``$ref`` are ignored);
* ``discriminator`` dropped; each tagged member instead *requires* its tag
  (pydantic does, even when the tag has a default);
* one ``if``/``then`` per experiment kind on the ``experiment`` key.

Write it to a file with ``python -m benchctl.protocol.schema OUT.json`` and point
editors at it with a first line ``# yaml-language-server: $schema=OUT.json``.
"""

from __future__ import annotations

import json
import sys
from typing import Any

DRAFT7 = "http://json-schema.org/draft-07/schema#"

_DEFS_PREFIX = "#/$defs/"
_DEFINITIONS_PREFIX = "#/definitions/"


def _rename_refs(node: Any, rename: dict[str, str]) -> Any:
    if isinstance(node, dict):
        out: dict[str, Any] = {}
        for k, v in node.items():
            if k == "$ref" and isinstance(v, str) and v.startswith(_DEFS_PREFIX):
                name = v[len(_DEFS_PREFIX) :]
                out[k] = _DEFINITIONS_PREFIX + rename.get(name, name)
            elif k == "discriminator" and isinstance(v, dict) and "mapping" in v:
                out[k] = {
                    **v,
                    "mapping": {t: _rename_refs({"$ref": r}, rename)["$ref"] for t, r in v["mapping"].items()},
                }
            else:
                out[k] = _rename_refs(v, rename)
        return out
    if isinstance(node, list):
        return [_rename_refs(v, rename) for v in node]
    return node


def _to_draft7(node: Any, *, in_properties: bool = False) -> Any:
    """Rewrite a pydantic (2020-12) schema fragment as draft-07 (``$refs`` already renamed)."""
    if isinstance(node, list):
        return [_to_draft7(v) for v in node]
    if not isinstance(node, dict):
        return node
    if in_properties:  # keys are property names, values are schemas
        props = {k: _to_draft7(v) for k, v in node.items()}
        for k, v in props.items():
            # pydantic's automatic titles ("Supply Bar") hide the unit; the key itself is the clearest title
            if isinstance(v, dict) and v.get("title", k.replace("_", " ").title()) == k.replace("_", " ").title():
                v["title"] = k
        return props
    out: dict[str, Any] = {}
    for k, v in node.items():
        if k in ("properties", "patternProperties", "definitions", "$defs"):
            out[k] = _to_draft7(v, in_properties=True)
        else:
            out[k] = _to_draft7(v)
    disc = out.get("discriminator")
    if isinstance(disc, dict) and "propertyName" in disc:
        del out["discriminator"]
        prop = disc["propertyName"]
        for key in ("oneOf", "anyOf"):
            if key in out:
                out[key] = [{"allOf": [m], "required": [prop]} for m in out[key]]
    if "$ref" in out and len(out) > 1:
        ref = out.pop("$ref")
        out["allOf"] = [{"$ref": ref}] + list(out.get("allOf", []))
    if "patternProperties" in out and "additionalProperties" not in out:
        out["additionalProperties"] = False  # dict keys constrained by a pattern: nothing else is valid
    if "prefixItems" in out:  # tuples: draft-07 spells them as an items array
        items = out.pop("prefixItems")
        if out.get("items") is False:
            out["additionalItems"] = False
        out["items"] = items
    if "dependentRequired" in out:
        out["dependencies"] = out.pop("dependentRequired")
    return out


def json_schema() -> dict:
    """Draft-07 JSON Schema accepting exactly the protocols of the registered experiment kinds.

    Returns
    -------
    dict
        ``$schema`` draft-07, ``definitions`` holding one ``protocol.<kind>``
        schema per kind plus the sections they use, and an ``allOf`` of
        ``if experiment == kind then protocol.<kind>``.
    """
    from benchctl import experiments

    registry = experiments.kinds()
    definitions: dict[str, Any] = {}
    branches = []
    for kind, module in registry.items():
        raw = module.ProtocolModel.model_json_schema(mode="validation")
        defs = raw.pop("$defs", {})
        # sections shared by several kinds keep their name; a clash gets the kind as prefix
        rename = {}
        for name, d in defs.items():
            if name in definitions and definitions[name] != _to_draft7(_rename_refs(d, {})):
                rename[name] = f"{kind}.{name}"
        for name, d in defs.items():
            definitions[rename.get(name, name)] = _to_draft7(_rename_refs(d, rename))
        top = _to_draft7(_rename_refs(raw, rename))
        top["title"] = f"{kind} protocol"
        definitions[f"protocol.{kind}"] = top
        branches.append(
            {
                "if": {"properties": {"experiment": {"const": kind}}, "required": ["experiment"]},
                "then": {"$ref": f"{_DEFINITIONS_PREFIX}protocol.{kind}"},
            }
        )
    kinds = list(registry)
    return {
        "$schema": DRAFT7,
        "title": "benchctl protocol",
        "description": "A benchctl experiment protocol for the pneumatic vane-motor servo bench. "
        "The 'experiment' key selects the kind and with it the remaining sections. "
        "Units are in the key names (supply_bar is GAUGE pressure).",
        "type": "object",
        "required": ["experiment"],
        "properties": {
            "experiment": {
                "title": "Experiment",
                "description": "experiment kind; one of: " + ", ".join(kinds),
                "type": "string",
                "enum": kinds,
            },
        },
        "allOf": branches,
        "definitions": dict(sorted(definitions.items())),
    }


def main(argv: list[str] | None = None) -> int:
    """``python -m benchctl.protocol.schema [OUT.json]``: write (or print) the schema.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments; the first, if any, is the output file (UTF-8). Default: ``sys.argv[1:]``.
        Without arguments the schema is written to standard output.

    Returns
    -------
    int
        The exit status, 0.
    """
    argv = sys.argv[1:] if argv is None else argv
    text = json.dumps(json_schema(), indent=2, ensure_ascii=False) + "\n"
    if argv:
        with open(argv[0], "w", encoding="utf-8") as fh:
            fh.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
