"""The protocol JSON Schema: draft-07, for editors (yaml-language-server) and CI.

It must be a valid draft-07 schema with nothing from later drafts, accept every
protocol in ``protocols/``, reject wrong files, and document every key.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import jsonschema
import pytest
import yaml

from benchctl import experiments
from benchctl.protocol import json_schema, load_protocol
from benchctl.protocol.schema import main

PROTOCOLS = sorted(Path("protocols").glob("*.yaml"))

LATER_DRAFT_KEYWORDS = {
    "$defs",
    "$anchor",
    "$dynamicRef",
    "$dynamicAnchor",
    "$recursiveRef",
    "$recursiveAnchor",
    "$vocabulary",
    "prefixItems",
    "unevaluatedProperties",
    "unevaluatedItems",
    "dependentRequired",
    "dependentSchemas",
    "minContains",
    "maxContains",
    "discriminator",
}


def _schemas(node, in_properties=False):
    """Every sub-schema (dicts that are schemas, not property-name maps)."""
    if isinstance(node, list):
        for v in node:
            yield from _schemas(v)
    elif isinstance(node, dict):
        if in_properties:
            for v in node.values():
                yield from _schemas(v)
            return
        yield node
        for k, v in node.items():
            if k in ("properties", "patternProperties", "definitions"):
                yield from _schemas(v, in_properties=True)
            elif k not in ("enum", "const", "default", "required", "examples"):
                yield from _schemas(v)


@pytest.fixture(scope="module")
def schema():
    return json_schema()


@pytest.fixture(scope="module")
def validator(schema):
    return jsonschema.Draft7Validator(schema)


def _valid_protocol() -> dict:
    return yaml.safe_load(Path("protocols/positioning_5m.yaml").read_text())


def test_schema_is_valid_draft_07(schema):
    assert schema["$schema"] == "http://json-schema.org/draft-07/schema#"
    jsonschema.Draft7Validator.check_schema(schema)
    json.dumps(schema)  # plain JSON


def test_schema_uses_no_keyword_from_later_drafts(schema):
    used = {k for s in _schemas(schema) for k in s}
    assert not used & LATER_DRAFT_KEYWORDS


def test_every_ref_points_into_definitions(schema):
    refs = [s["$ref"] for s in _schemas(schema) if "$ref" in s]
    assert refs
    for ref in refs:
        assert ref.startswith("#/definitions/"), ref
        assert ref[len("#/definitions/") :] in schema["definitions"], ref


def test_ref_has_no_sibling_keywords_that_draft_07_would_ignore(schema):
    for s in _schemas(schema):
        if "$ref" in s:
            assert set(s) == {"$ref"}, s


def test_schema_covers_every_registered_kind(schema):
    assert schema["properties"]["experiment"]["enum"] == list(experiments.kinds())
    for kind in experiments.kinds():
        assert f"protocol.{kind}" in schema["definitions"]


def test_every_key_is_titled_and_documented_for_editors(schema):
    for name, definition in schema["definitions"].items():
        for key, prop in definition.get("properties", {}).items():
            assert prop.get("title") == key, (name, key)
            if "const" not in prop:  # union tags such as controller kind are self-explanatory
                assert prop.get("description"), (name, key)


@pytest.mark.parametrize("path", PROTOCOLS, ids=lambda p: p.name)
def test_every_shipped_protocol_validates_against_the_schema(validator, path):
    assert PROTOCOLS, "no protocols found"
    errors = list(validator.iter_errors(yaml.safe_load(path.read_text())))
    assert not errors, [e.message for e in errors]


def _broken(change):
    data = _valid_protocol()
    change(data)
    return data


@pytest.mark.parametrize(
    "what, change",
    [
        ("unknown key", lambda d: d["positioning"].update(tolerence_deg=1.0)),
        ("supply above 6 bar gauge", lambda d: d["bench"].update(supply_bar=7.0)),
        ("negative tube", lambda d: d["bench"]["tubes"].update(exhaust_m=-1.0)),
        ("zero tolerance", lambda d: d["positioning"].update(tolerance_deg=0)),
        ("missing count", lambda d: d["trials"].pop("count")),
        ("count as text", lambda d: d["trials"].update(count="ten")),
        ("unknown experiment", lambda d: d.update(experiment="positoning")),
        ("missing experiment", lambda d: d.pop("experiment")),
        ("controller without kind", lambda d: d["controller"].pop("kind")),
        ("both move_deg and setpoints_deg", lambda d: d["trials"].update(setpoints_deg=[10.0])),
        ("bad effect name", lambda d: d["bench"].update(effects={"Bad-Name": {}})),
        ("only unrelated keys", lambda d: d.clear() or d.update({"x": 1})),
    ],
)
def test_a_wrong_protocol_fails_the_schema(validator, what, change):
    assert not validator.is_valid(_broken(change)), what


@pytest.mark.parametrize("document", [[], "positioning", None], ids=["list", "string", "empty"])
def test_a_document_that_is_not_a_mapping_fails_the_schema(validator, document):
    assert not validator.is_valid(document)


def test_schema_and_loader_agree_on_the_shipped_protocols(validator):
    for path in PROTOCOLS:
        load_protocol(path)
        assert validator.is_valid(yaml.safe_load(path.read_text()))


def test_schema_can_be_written_to_a_file(tmp_path):
    out = tmp_path / "protocol.schema.json"
    assert main([str(out)]) == 0
    assert json.loads(out.read_text())["$schema"] == "http://json-schema.org/draft-07/schema#"


TOY_KIND = '''
from typing import Literal
from pydantic import Field
from benchctl.protocol.common import ProtocolBase, StrictModel

KIND = "toy"

class TrialsConfig(StrictModel):
    """A section whose name clashes with positioning's."""
    repeats: int = Field(..., ge=1, description="how many times")

class ProtocolModel(ProtocolBase):
    """A toy protocol."""
    experiment: Literal["toy"] = Field(..., description="experiment kind: toy")
    trials: TrialsConfig = Field(..., description="toy trials")
'''


@pytest.fixture
def toy_kind(tmp_path, monkeypatch):
    pkg = tmp_path / "extra_kinds"
    pkg.mkdir()
    (pkg / "toy.py").write_text(TOY_KIND)
    monkeypatch.setattr(experiments, "__path__", list(experiments.__path__) + [str(pkg)])
    monkeypatch.setattr(experiments, "_registry", None)
    yield
    sys.modules.pop("benchctl.experiments.toy", None)
    experiments._registry = None


def test_a_new_kind_appears_in_the_schema_and_clashing_section_names_are_kept_apart(toy_kind):
    schema = json_schema()
    jsonschema.Draft7Validator.check_schema(schema)
    validator = jsonschema.Draft7Validator(schema)
    kinds = schema["properties"]["experiment"]["enum"]
    assert "toy" in kinds and "positioning" in kinds and kinds == sorted(kinds)
    toy = {"name": "t", "experiment": "toy", "bench": {"supply_bar": 3}, "trials": {"repeats": 2}}
    assert validator.is_valid(toy)
    assert not validator.is_valid({**toy, "trials": {"repeats": 0}})
    assert validator.is_valid(_valid_protocol())  # positioning's TrialsConfig is untouched
    assert not validator.is_valid({**_valid_protocol(), "trials": {"repeats": 2}})
