"""Protocols: YAML files describing an experiment, validated into pydantic models.

Public API
----------
load_protocol(path, overrides=()) -> LoadedProtocol
    Load, override (``--set KEY=VALUE``) and validate one file; raises
    :class:`ProtocolError` listing every :class:`Problem` at ``file:line:col``.
validate_files(paths) -> list[Problem]
    ``benchctl validate``: all problems of all files (empty: valid).
json_schema() -> dict
    Draft-07 JSON Schema of every registered experiment kind, for editors and CI.
"""

from benchctl.protocol.common import (
    BenchConfig,
    Hint,
    NpsLoadConfig,
    ProtocolBase,
    PronyBrakeConfig,
    RigConfig,
    TubesConfig,
    cross_field_error,
)
from benchctl.protocol.errors import OVERRIDE_FILE, Problem, ProtocolError
from benchctl.protocol.loader import LoadedProtocol, load_protocol, parse_override, validate_files
from benchctl.protocol.schema import json_schema

__all__ = [
    "BenchConfig",
    "Hint",
    "NpsLoadConfig",
    "ProtocolBase",
    "PronyBrakeConfig",
    "RigConfig",
    "TubesConfig",
    "cross_field_error",
    "OVERRIDE_FILE",
    "Problem",
    "ProtocolError",
    "LoadedProtocol",
    "load_protocol",
    "parse_override",
    "validate_files",
    "json_schema",
]
