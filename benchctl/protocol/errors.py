"""Protocol problems: what is wrong, and exactly where.

Every problem found while loading a protocol is a :class:`Problem` pinned to a
``file:line:col`` position (1-based), so that editors and terminals can jump to
it. A :class:`ProtocolError` carries *all* problems of a file at once; callers
print ``str(problem)`` one per line and exit with code 2.
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: Pseudo file name used for problems caused by ``--set KEY=VALUE`` overrides.
OVERRIDE_FILE = "--set"


@dataclass(frozen=True, order=True)
class Problem:
    """One problem in a protocol, at a 1-based line and column.

    Parameters
    ----------
    file : str
        Path of the protocol file as given by the user, or ``"--set"`` for a
        problem caused by a command-line override.
    line, col : int
        1-based position of the offending key or value (``1, 1`` for overrides
        and for problems that concern the whole file).
    message : str
        Human-readable description, in physical terms where it applies.

    Examples
    --------
    >>> str(Problem("p.yaml", 3, 15, "bench.supply_bar: 7.0 bar gauge is above the 6 bar limit of the bench"))
    'p.yaml:3:15: bench.supply_bar: 7.0 bar gauge is above the 6 bar limit of the bench'
    """

    file: str
    line: int
    col: int
    message: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}: {self.message}"

    def to_dict(self) -> dict:
        """Machine-readable form (``benchctl validate --format json``)."""
        return {"file": self.file, "line": self.line, "col": self.col, "message": self.message}


@dataclass
class ProtocolError(Exception):
    """A protocol could not be loaded; ``problems`` lists every reason, sorted by position."""

    problems: list[Problem] = field(default_factory=list)

    def __post_init__(self) -> None:
        super().__init__(self.__str__())

    def __str__(self) -> str:
        return "\n".join(str(p) for p in self.problems)
