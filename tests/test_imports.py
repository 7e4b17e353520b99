"""The tree engine and the behaviours import without pybullet or torch."""

from __future__ import annotations

import subprocess
import sys


def test_engine_and_behaviours_import_without_simulator_or_torch():
    code = (
        "import sys, behaviours, bt_grasp.tree, bt_grasp.tools.cli;"
        "behaviours.default_registry();"
        "heavy = [m for m in ('pybullet', 'torch') if m in sys.modules];"
        "print(heavy); sys.exit(1 if heavy else 0)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
