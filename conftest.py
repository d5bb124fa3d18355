"""Repository root on ``sys.path`` so that tests import the plain packages beside ``benchctl`` (``independent``)."""

import sys
from pathlib import Path

_ROOT = str(Path(__file__).resolve().parent)
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)
