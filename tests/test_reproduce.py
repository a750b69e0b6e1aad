"""`remus-jax reproduce`: results beside the paper's statements, cached, resumable."""

import json

import pytest

from remus_jax import reproduce
from remus_jax.cli import main

CHEAP = ["table5_verdicts", "eq15_criteria", "robust_design"]


def test_results_report_and_cache(tmp_path):
    messages = []
    res = reproduce.run_all(tmp_path, only=CHEAP, progress=messages.append)
    assert list(res) == CHEAP
    verdicts = [s["verdict"] for r in res.values() for s in r["statements"]]
    assert verdicts.count("agree") == 4 + 2 and "differ" not in verdicts
    report = (tmp_path / "report.md").read_text()
    assert "| table5_verdicts |" in report and "saddle" in report and "a22 = 35.5" in report
    assert json.loads((tmp_path / "results.json").read_text())["eq15_criteria"]["criteria"]["cfd"]["GJ_minus_HI"] < 0
    # A rerun reuses what is there; a result cut short (bad JSON) is redone.
    (tmp_path / "cache" / "eq15_criteria.json").write_text("{ truncated")
    messages.clear()
    reproduce.run_all(tmp_path, only=CHEAP, progress=messages.append)
    assert messages == ["[1/3] table5_verdicts: cached", "[2/3] eq15_criteria ...", "[3/3] robust_design: cached"]
    # Running one result keeps the others in the report.
    reproduce.run_all(tmp_path, only=["eq15_criteria"], force=True)
    assert set(json.loads((tmp_path / "results.json").read_text())) == set(CHEAP)


def test_unknown_result_is_refused(tmp_path):
    with pytest.raises(reproduce.ParameterError, match="unknown result"):
        reproduce.run_all(tmp_path, only=["fig99"])


def test_cli_reproduce_only_and_bad_out(capsys, tmp_path):
    assert main(["reproduce", "--out", str(tmp_path), "--only", "eq15_criteria"]) == 0
    out = capsys.readouterr().out
    assert "[     agree]" in out and "report.md" in out
    assert main(["reproduce", "--out", "/proc/forbidden"]) == 2
    err = capsys.readouterr().err
    assert "--out: cannot write" in err and err.count("\n") == 1


def test_an_experiment_script_runs_on_its_own(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "experiments" / "eq15_criteria.py"
    p = subprocess.run([sys.executable, str(script), "--out", str(tmp_path)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "[agree] cfd: Eq. 15 fails" in p.stdout
    assert (tmp_path / "cache" / "eq15_criteria.json").exists()
