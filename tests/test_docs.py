"""The documentation site builds without a warning (`mkdocs build --strict`)."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np


ROOT = Path(__file__).resolve().parents[1]


def test_mkdocs_build_strict(tmp_path):
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    p = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"), "-d", str(tmp_path / "site")],
        capture_output=True, text=True, cwd=ROOT, env=env,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    # One API page per concept, each rendering its docstrings.
    model = (tmp_path / "site" / "api" / "model" / "index.html").read_text()
    design = (tmp_path / "site" / "api" / "design" / "index.html").read_text()
    assert "reduced_coefficients" in model and "optimise_rudder" in design


def test_the_tutorial_runs_as_written(tmp_path, monkeypatch, capsys):
    """Every Python block of docs/tutorial.md, in order, in one namespace; then the Monte
    Carlo block once more, which must read both runs back from their stores."""
    import re

    text = (ROOT / "docs" / "tutorial.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 6
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    for block in blocks:
        exec(compile(block, "docs/tutorial.md", "exec"), ns)  # noqa: S102 - our own documentation
    runs = ns["runs"]
    assert 350 < runs["optimised"].summary()["final_x"]["mean"] < 450  # "about 400 m along the track"
    nominal = runs["nominal"].summary()
    assert 130 < nominal["distance_from_start"]["mean"] < 170  # "about 150 m from its start"
    assert nominal["water_distance"]["quantiles"]["0.95"] < 10  # "in the water within about 10 m"
    assert np.hypot(*nominal["mean_final_position"]) < 20  # "a few metres"
    assert 440 < runs["optimised"].summary()["water_distance"]["mean"] < 450  # "about 449 m"
    mc_block = next(b for b in blocks if "run_montecarlo" in b)
    exec(compile(mc_block, "docs/tutorial.md", "exec"), ns)
    assert all(r.resumed_chunks == (0,) for r in ns["runs"].values())
    assert (tmp_path / "mc" / "tracks.png").stat().st_size > 1000
