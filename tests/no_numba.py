"""Run a test module's function where numba cannot be imported (common/jit.py's plain-Python
path), for the tests that compare the compiled kernels with their Python forms to the bit."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def call_without_numba(module: str, func: str) -> Any:
    """tests/<module>.py's ``func()`` in a subprocess with numba blocked; its JSON result."""
    code = ("import json, sys; sys.modules['numba'] = None; "
            f"sys.path[:0] = [{str(ROOT)!r}, {str(ROOT / 'tests')!r}]; "
            "import common.jit as j; assert not j.HAVE_NUMBA; "
            f"import {module} as t; print(json.dumps(t.{func}()))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])
