"""Test doubles shared by the test modules."""

from __future__ import annotations

import numpy as np


class ListSink:
    """A :class:`benchctl.backends.Sink` that keeps what a backend delivers in memory.

    ``parts`` maps each signal to the arrays of its sample blocks, ``events`` lists ``(kind, detail)``.
    """

    def __init__(self):
        self.parts: dict[str, list] = {}
        self.events: list[tuple[str, dict]] = []

    def samples(self, trial, s, off=0.0):
        for k, v in s.items():
            self.parts.setdefault(k, []).append(np.asarray(v))

    def event(self, kind, t=0.0, trial=None, t_offset_s=0.0, **detail):
        self.events.append((kind, detail))

    def arrays(self) -> dict[str, np.ndarray]:
        """Every signal's samples, concatenated."""
        return {k: np.concatenate(v) for k, v in self.parts.items()}
