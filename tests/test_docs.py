"""The documentation site builds without a warning (`mkdocs build --strict`)."""

import os
import subprocess
import sys
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]


def test_mkdocs_build_strict(tmp_path):
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    p = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"), "-d", str(tmp_path / "site")],
        capture_output=True, text=True, cwd=ROOT, env=env,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    assert "reduced_coefficients" in api and "optimise_rudder" in api
