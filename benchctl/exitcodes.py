"""The exit codes every ``benchctl`` command uses (docs/architecture.md, "Commands and exit codes").

A nightly CI job reads them: 0 and 1 are verdicts on a run that completed, 2 and 3 say that no verdict
could be reached, and why.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["ExitCode"]


class ExitCode(IntEnum):
    """Process exit status of a ``benchctl`` command.

    Examples
    --------
    >>> int(ExitCode.BAD_INPUT)
    2
    >>> ExitCode.verdict(False)
    <ExitCode.ACCEPTANCE_FAILED: 1>
    """

    OK = 0
    """Done; for ``run``, ``campaign``, ``compare``, ``nightly``: the acceptance criteria are met."""
    ACCEPTANCE_FAILED = 1
    """The run completed and its verdict is no (acceptance failed, a regression, no model that passes)."""
    BAD_INPUT = 2
    """Bad input (protocol, option, CSV, run folder), reported as ``file:line: what is wrong``."""
    INCOMPLETE = 3
    """The run did not complete: interrupted (Ctrl-C, SIGTERM), a backend or rig fault."""

    @classmethod
    def verdict(cls, passed: bool) -> "ExitCode":
        """``OK`` when ``passed``, else ``ACCEPTANCE_FAILED``.

        Parameters
        ----------
        passed : bool
            Whether the acceptance criteria are met.

        Returns
        -------
        ExitCode
            ``OK`` (0) or ``ACCEPTANCE_FAILED`` (1).
        """
        return cls.OK if passed else cls.ACCEPTANCE_FAILED
