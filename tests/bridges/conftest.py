"""Tests of more than one bridge (tests/bridges/test_*.py) reuse the per-transport tests'
helpers: their folders are put on the import path here, before any of them is collected."""

import sys
from pathlib import Path

_HERE = Path(__file__).resolve().parent
for _sub in ("can", "zenoh"):
    if str(_HERE / _sub) not in sys.path:
        sys.path.insert(0, str(_HERE / _sub))
