"""What the commands write into --out: every figure as PNG and SVG with a caption line
(in the JSON's `figures` and `captions`, and one `wrote A.png, A.svg: caption` line per
figure in the text output), `portrait`'s per-state results (states.csv) against
`rj.phase_portrait`, each command run twice into the same folder, and the aliases
`analyze`, `portrait --samples` and `portrait --horizon`.

The sizes are those of the commands' own tests (tests/test_cli.py, tests/test_design_front.py),
and this file's name sorts after theirs, so that their compiled programs come from the
shared cache (tests/conftest.py). `manoeuvre` and `codesign`, whose first runs compile the
most, are run twice into one folder by their own tests (tests/test_cli_manoeuvre.py,
tests/test_codesign.py), with the same checks."""

import csv
from pathlib import Path

import numpy as np
import pytest

import remus_jax as rj
from helpers import check_figures, check_wrote_lines, run_cli, strict_json
from remus_jax.cli import build_parser


def twice(capsys, folder: Path, *argv, **expect):
    """ARGV --out FOLDER --json, then ARGV --out FOLDER again (a table or summary): both
    succeed; the first's figures and captions are checked, and the second prints one
    `wrote` line per figure with its caption. Returns the first's JSON."""
    rc, out, err = run_cli(capsys, *argv, "--out", str(folder), "--json")
    assert rc == 0, err
    d = strict_json(out)
    captions = check_figures(d, folder)
    for stem in expect.get("stems", ()):
        assert stem in captions
    rc, out, err = run_cli(capsys, *argv, "--out", str(folder))
    assert rc == 0, err  # the folder holds a previous output of the same command: reused
    check_wrote_lines(out, folder, captions)
    return d


def read_states(path: Path) -> dict:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["u_initial", "v_initial", "r_initial", "u_final", "v_final", "r_final", "fate", "label",
                             "t_settled", "status", "status_name"]
    return {k: [r[k] for r in rows] for k in rows[0]}


def test_portrait_writes_per_state_results_and_svg_twice(capsys, tmp_path):
    argv = ["portrait", "--preset", "cfd", "--samples", "64", "--horizon", "60", "--current-speed", "0.5",
            "--trajectories", "8"]
    d = twice(capsys, tmp_path, *argv, stems=("portrait", "portrait_3d", "settling", "current"))
    assert d["states_file"] == str(tmp_path / "states.csv") and d["n"] == 64 and "fate" not in d  # a summary
    s = read_states(tmp_path / "states.csv")
    # The same input in Python: the CLI's sample (seed 0) over the same horizon.
    v = rj.preset("cfd")
    T = rj.thrust_for_speed(v, 1.5)
    p = rj.phase_portrait(v, T, rj.sample_box(64, float(rj.forward_speed(v, T)), seed=0), t1=60.0)
    as_floats = lambda *keys: np.array([[float(x) for x in s[k]] for k in keys]).T  # noqa: E731
    np.testing.assert_array_equal(as_floats("u_initial", "v_initial", "r_initial"), p.initial)
    np.testing.assert_array_equal(as_floats("u_final", "v_final", "r_final"), p.final)
    np.testing.assert_array_equal([int(x) for x in s["fate"]], p.fate)
    names = {i: lab for i, lab in enumerate(p.labels)} | {-1: "none", -2: "failed"}
    assert s["label"] == [names[i] for i in p.fate]
    np.testing.assert_array_equal(as_floats("t_settled")[:, 0], p.t_settled)  # nan where not settled
    assert [int(x) for x in s["status"]] == list(p.status) and set(s["status_name"]) == {"success"}


def test_portrait_and_analyse_aliases(capsys):
    parse = build_parser().parse_args
    a, b = parse(["portrait", "--samples", "5", "--horizon", "7"]), parse(["portrait", "--n", "5", "--t1", "7"])
    assert (a.n, a.t1) == (b.n, b.t1) == (5, 7.0)
    rc, out, err = run_cli(capsys, "portrait", "--samples", "0")
    assert rc == 2 and err == "remus-jax: error: --samples: must be >= 1 (got 0)\n"  # the flag as typed
    rc, _, err = run_cli(capsys, "portrait", "--n", "0")
    assert rc == 2 and err.startswith("remus-jax: error: --n: must be >= 1")
    rc, american, _ = run_cli(capsys, "analyze", "--preset", "prestero", "--json")
    rc2, british, _ = run_cli(capsys, "analyse", "--preset", "prestero", "--json")
    assert rc == rc2 == 0 and strict_json(american) == strict_json(british)


def test_design_twice(capsys, tmp_path):
    d = twice(capsys, tmp_path, "design", "--preset", "cfd", "--sweep-points", "12",
              stems=("fig14_arm", "fig14_area", "stability_map"))
    assert f"{d['critical_arm_scale']:.4f}" in d["captions"]["fig14_arm"]


def test_design_pareto_twice(capsys, tmp_path):
    # (--movable draws movable.png through the same helper; tests/test_design_front.py runs it.)
    twice(capsys, tmp_path, "design", "--preset", "cfd", "--pareto", "--margins", "0,0.1,0.25", stems=("front",))


def test_montecarlo_twice(capsys, tmp_path):
    d = twice(capsys, tmp_path, "montecarlo", "--samples", "14", "--group", "4", "--chunk", "8", "--horizon", "30",
              stems=("tracks", "histograms", "deviation"))
    assert strict_json((tmp_path / "summary.json").read_text())["captions"] == d["captions"]


def test_out_folder_accepts_svg_twins_only_of_its_figures(tmp_path):
    from remus_jax.cli import _common, portrait

    (tmp_path / "portrait.svg").write_text("<svg/>")
    (tmp_path / "states.csv").write_text("")
    assert _common.output_folder(tmp_path, "portrait", portrait.OUTPUTS) == tmp_path
    (tmp_path / "mine.svg").write_text("<svg/>")
    with pytest.raises(rj.ParameterError, match=r"does not write \(mine.svg\)"):
        _common.output_folder(tmp_path, "portrait", portrait.OUTPUTS)
