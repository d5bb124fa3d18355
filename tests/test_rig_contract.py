"""The Structured Text under ``plc/`` and the contract table in ``benchctl/backends/plc_contract.py`` cannot drift apart.

Every ``plc/*.st`` is parsed with blark (a grammar of IEC 61131-3 as TwinCAT writes it), and the parsed
declarations are compared with the table: the global variable list declares each contract symbol with
its type, array bounds and string length, and nothing the table does not know; the constants (contract
version, ring sizes, limits, the safe output) are the table's; the log and input blocks have the
table's shape; the enumerations have the table's members, values and base types.
"""

from __future__ import annotations

import operator
from pathlib import Path

import blark
import pytest
from blark import transform as tf

from benchctl.backends import plc_contract as K
from benchctl.signals import P_ATM_PA

PLC = Path(__file__).resolve().parents[1] / "plc"
ST_FILES = sorted(PLC.glob("*.st"))

_OPS = {"+": operator.add, "-": operator.sub, "*": operator.mul}


def _parse(path: Path) -> tf.SourceCode:
    result = blark.parse_source_code(path.read_text(), fn=str(path))
    assert result.exception is None, f"{path.name}: {result.exception}"
    return result.transform()


def _value(expr, constants: dict):
    """The value of a constant expression of the declarations (literals, named constants, + - *)."""
    if isinstance(expr, tf.Integer):
        return int(str(expr.value), 0)
    if isinstance(expr, tf.Real):
        return float(str(expr.value))
    if isinstance(expr, tf.SimpleVariable):
        return constants[str(expr.name)]
    if isinstance(expr, tf.ParenthesizedExpression):
        return _value(expr.expr, constants)
    if isinstance(expr, tf.UnaryOperation) and str(expr.op) == "-":
        return -_value(expr.expr, constants)
    if isinstance(expr, tf.BinaryOperation):
        return _OPS[str(expr.op)](_value(expr.left, constants), _value(expr.right, constants))
    raise TypeError(f"not a constant expression: {expr!r}")


def _type(init, constants: dict) -> tuple:
    """A declaration's type as ``(base, dims)``: dims the array bounds ``((lo, hi), ...)``, or the string length."""
    if isinstance(init, tf.ArrayTypeInitialization):
        dims = tuple((_value(r.start, constants), _value(r.stop, constants)) for r in init.spec.subranges)
        return str(init.spec.type.type_name), dims
    spec = init.spec.type
    if isinstance(spec, tf.StringTypeSpecification):
        return str(spec.type_name), _value(spec.length.length, constants)
    return str(spec), None


def _contract_type(iec: str) -> tuple:
    """The same ``(base, dims)`` of a contract table entry, by parsing it as a declaration."""
    src = f"VAR_GLOBAL\n    x : {iec};\nEND_VAR\n"
    decl = blark.parse_source_code(src).transform().items[0].items[0]
    return _type(decl.init, {})


@pytest.fixture(scope="module")
def gvl() -> dict:
    """``constants`` (name -> value) and ``variables`` (name -> (base, dims)) of GVL_Bench.st."""
    blocks = _parse(PLC / "GVL_Bench.st").items
    constants: dict = {}
    variables: dict = {}
    for blk in blocks:
        is_const = "CONSTANT" in str(blk.attrs or "")
        for d in blk.items:
            for v in d.spec.variables:
                if is_const:
                    constants[str(v)] = _value(d.init.value, constants)
    for blk in blocks:
        if "CONSTANT" in str(blk.attrs or ""):
            continue
        for d in blk.items:
            for v in d.spec.variables:
                variables[str(v)] = _type(d.init, constants)
    return {"constants": constants, "variables": variables}


@pytest.fixture(scope="module")
def duts() -> dict:
    """The data types of DUT_Bench.st by name."""
    return {str(it.declaration.name): it.declaration for it in _parse(PLC / "DUT_Bench.st").items}


@pytest.mark.parametrize("path", ST_FILES, ids=[p.name for p in ST_FILES])
def test_every_structured_text_file_parses(path):
    _parse(path)


def test_the_structured_text_files_are_there():
    assert {p.name for p in ST_FILES} >= {
        "GVL_Bench.st",
        "DUT_Bench.st",
        "MAIN.st",
        "FB_Pid.st",
        "FB_Brake.st",
        "FB_StateFeedback.st",
        "FB_RingLogger.st",
        "FB_Watchdog.st",
    }


def test_the_parser_refuses_a_broken_declaration():
    bad = blark.parse_source_code("VAR_GLOBAL\n    x : INT := ;\nEND_VAR\n")
    assert bad.exception is not None


def test_gvl_declares_every_contract_symbol_with_its_type_and_bounds(gvl):
    declared = gvl["variables"]
    for s in K.SYMBOLS:
        assert s.name in declared, f"{s.name} is in the contract but not declared in GVL_Bench.st"
        assert declared[s.name] == _contract_type(s.iec), f"{s.name}: GVL {declared[s.name]}, contract {s.iec}"


def test_gvl_declares_nothing_the_contract_does_not_know(gvl):
    known = {s.name for s in K.SYMBOLS} | {"aLog", "aOlIn"}  # the rings, addressed by log_block / ol_block
    extra = set(gvl["variables"]) - known
    assert not extra, f"declared in GVL_Bench.st, missing from the contract table: {sorted(extra)}"


def test_gvl_constants_are_the_contracts(gvl):
    c = gvl["constants"]
    assert c["CONTRACT_VERSION"] == K.CONTRACT_VERSION
    assert (c["BLOCK_LEN"], c["LOG_BLOCKS"], c["OL_BLOCKS"]) == (K.BLOCK_LEN, K.LOG_BLOCKS, K.OL_BLOCKS)
    assert (c["N_LOG_COLS"], c["N_OL_COLS"]) == (K.N_LOG_COLS, K.N_OL_COLS)
    assert (c["SUPPLY_MAX_BAR"], c["SUPPLY_TRIP_BAR"]) == (K.SUPPLY_MAX_BAR, K.SUPPLY_TRIP_BAR)
    assert c["SAFE_U_PROP_V"] == K.SAFE_U_PROP_V
    assert c["P_ATM_PA"] == P_ATM_PA


def test_the_rings_hold_the_contracts_blocks(gvl):
    c = gvl["constants"]
    assert gvl["variables"]["aLog"] == ("ST_LogBlock", ((0, c["LOG_BLOCKS"] - 1),))
    assert gvl["variables"]["aOlIn"] == ("ST_OlBlock", ((0, c["OL_BLOCKS"] - 1),))


@pytest.mark.parametrize("name, cols", [("ST_LogBlock", K.N_LOG_COLS), ("ST_OlBlock", K.N_OL_COLS)])
def test_a_block_is_block_len_samples_of_every_column_in_lreal(duts, name, cols):
    (elem,) = duts[name].declarations
    assert [str(v.variable.name) for v in elem.variables] == ["aVal"]
    assert _type(elem.init, {}) == ("LREAL", ((0, K.BLOCK_LEN - 1), (0, cols - 1)))


@pytest.mark.parametrize(
    "name, enum, base",
    [("E_BenchState", K.State, "INT"), ("E_BenchCommand", K.Command, "UDINT"), ("E_BenchError", K.Error, "UDINT")],
)
def test_enumerations_have_the_contracts_members_values_and_base_type(duts, name, enum, base):
    spec = duts[name].init.spec
    assert str(spec.type_name) == base
    members = {str(v.name): _value(v.value, {}) for v in spec.values}
    assert members == {m.name: m.value for m in enum}


def test_the_array_shapes_the_backends_use_are_the_declared_bounds(gvl):
    # the rig backend and the emulator size their buffers with plc_contract.array_shape
    arrays = [s for s in K.SYMBOLS if s.iec.startswith("ARRAY")]
    assert arrays
    for s in arrays:
        _, dims = gvl["variables"][s.name]
        assert K.array_shape(s.iec) == tuple(hi - lo + 1 for lo, hi in dims), s.name
