"""`remus-jax reproduce`: results beside the paper's statements, cached, resumable."""

import json

import pytest

from helpers import assert_one_line_error, run_cli
from helpers import strict_json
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
    assert strict_json((tmp_path / "results.json").read_text())["eq15_criteria"]["criteria"]["cfd"]["GJ_minus_HI"] < 0
    # The per-result files live in DIR/cache/, not in a results/ folder inside the results folder.
    assert (tmp_path / reproduce.CACHE / "table5_verdicts.json").exists() and not (tmp_path / "results").exists()
    # A rerun reuses what is there; a result cut short (bad JSON) is redone.
    (tmp_path / "cache" / "eq15_criteria.json").write_text("{ truncated")
    messages.clear()
    reproduce.run_all(tmp_path, only=CHEAP, progress=messages.append)
    assert messages == ["[1/3] table5_verdicts: cached", "[2/3] eq15_criteria ...", "[3/3] robust_design: cached"]
    # Running one result keeps the others in the report.
    reproduce.run_all(tmp_path, only=["eq15_criteria"], force=True)
    assert set(strict_json((tmp_path / "results.json").read_text())) == set(CHEAP)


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


def test_cli_reruns_into_its_own_folder(capsys, tmp_path):
    """`remus-jax reproduce` run again into the folder it wrote: the cache is reused, a
    run cut short resumes, --only adds a result, --force recomputes."""
    from remus_jax.cli import reproduce as command

    assert reproduce.CACHE in command.OUTPUTS  # the folder it writes is one it accepts
    out = tmp_path / "results"
    argv = ["reproduce", "--out", str(out), "--only", "eq15_criteria"]
    rc, stdout, err = run_cli(capsys, *argv)
    assert rc == 0, err
    assert "[1/1] eq15_criteria ..." in err and "[     agree] cfd: Eq. 15 fails" in stdout
    cached = out / reproduce.CACHE / "eq15_criteria.json"
    first = strict_json(cached.read_text())
    # What else a reproduce folder holds: figures, and a result cut short by Ctrl-C between
    # its temporary file and the rename.
    for name in ("fig14_arm.png", "fig14_arm.svg"):
        (out / name).write_bytes(b"figure")
    (out / reproduce.CACHE / "table5_verdicts.json.tmp").write_text("{ cut short")
    rc, rerun, err = run_cli(capsys, *argv)
    assert rc == 0, err
    assert "[1/1] eq15_criteria: cached" in err and "eq15_criteria ..." not in err
    assert strict_json(cached.read_text()) == first and rerun == stdout  # reused, not recomputed
    # Another result into the same folder: computed (its half-written file ignored), both reported.
    rc, _, err = run_cli(capsys, "reproduce", "--out", str(out), "--only", "table5_verdicts", "eq15_criteria")
    assert rc == 0, err
    assert "[1/2] table5_verdicts ..." in err and "[2/2] eq15_criteria: cached" in err
    assert set(strict_json((out / "results.json").read_text())) == {"table5_verdicts", "eq15_criteria"}
    assert "| table5_verdicts |" in (out / "report.md").read_text()
    # --force recomputes what --only names, and leaves the rest.
    rc, _, err = run_cli(capsys, *argv, "--force")
    assert rc == 0, err
    assert "[1/1] eq15_criteria ..." in err
    again = strict_json(cached.read_text())
    assert again["wall_s"] != first["wall_s"] and again["statements"] == first["statements"]
    assert set(strict_json((out / "results.json").read_text())) == {"table5_verdicts", "eq15_criteria"}
    # A file reproduce does not write still makes the folder foreign.
    (out / "notes.txt").write_text("mine")
    rc, _, err = run_cli(capsys, *argv)
    assert_one_line_error(rc, err, "holds files that remus-jax reproduce does not write (notes.txt)")


def test_an_experiment_script_runs_on_its_own(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "experiments" / "eq15_criteria.py"
    p = subprocess.run([sys.executable, str(script), "--out", str(tmp_path)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "[agree] cfd: Eq. 15 fails" in p.stdout
    assert (tmp_path / "cache" / "eq15_criteria.json").exists()


def test_report_has_a_summary_line_captions_and_each_figure_once(tmp_path):
    results = {
        "fig14": {"figures": ["o/fig14_arm.png", "o/fig14_arm.svg"], "captions": {"fig14_arm": "The pitchfork."},
                  "statements": [reproduce._statement("about 2", "1.9448", "agree", "agrees (the paper rounds): ..."),
                                 reproduce._statement("a claim", "a value", "differ", "a reason")]},
        "fig11": {"figures": ["o/fig11_portrait.png", "o/portrait.png"],  # a copy under the README's name
                  "captions": {"fig11_portrait": "Fig. 11."},
                  "statements": [reproduce._statement("x", "y", "agree"), reproduce._statement("z", "w", "new result")]},
        "old": {"figures": ["o/legacy.png"], "statements": []},  # a cached result from before captions
    }
    text = reproduce.write_report(results, tmp_path / "report.md").read_text()
    assert ("**Summary:** 4 statements over 3 results: 2 agree (1 where the paper rounds), 1 differ, "
            "1 new results beyond the paper.") in text
    lines = text.splitlines()
    at = lines.index("![fig14_arm](fig14_arm.png)")
    assert lines[at + 2] == "*fig14_arm:* The pitchfork."
    assert "![fig11_portrait](fig11_portrait.png)" in lines and "![portrait](portrait.png)" not in lines
    assert "![legacy](legacy.png)" in lines


def test_fig14_verdicts_are_computed_and_agree_where_the_paper_rounds(tmp_path):
    res = reproduce.fig14(tmp_path)
    assert [s["verdict"] for s in res["statements"]] == ["agree", "agree"]
    for s, key in zip(res["statements"], ("critical_arm_scale", "critical_area_scale")):
        assert s["reason"].startswith("agrees (the paper rounds)") and f"{res[key]:.4f}" in s["reason"]
        assert round(res[key]) == 2 and res[key] != 2.0
    assert set(res["captions"]) == {"fig14_arm", "fig14_area"}
    assert all((tmp_path / f"{stem}.png").stat().st_size > 10_000 for stem in res["captions"])


def test_publish_copies_the_figures_and_links_them_from_validation_md(tmp_path):
    out, docs = tmp_path / "results", tmp_path / "docs"
    out.mkdir()
    (out / "fig14_arm.png").write_bytes(b"png")
    (out / "fig14_arm.svg").write_bytes(b"svg")
    result = {"figures": [str(out / "fig14_arm.png"), str(out / "fig14_arm.svg")], "captions": {"fig14_arm": "Text."},
              "statements": [reproduce._statement("a", "b", "agree")]}
    (out / "results.json").write_text(json.dumps({"fig14": result}))
    written = reproduce.publish(out, docs)
    assert (docs / "figures" / "fig14_arm.png").read_bytes() == b"png" and not (docs / "figures" / "fig14_arm.svg").exists()
    text = (docs / "validation.md").read_text()
    assert text.startswith("# Validation report\n") and "![fig14_arm](figures/fig14_arm.png)" in text
    assert str(docs / "validation.md") in written


def test_the_manoeuvring_section_sets_the_nominal_loop_and_circle_beside_the_stable_designs(tmp_path):
    import remus_jax as rj

    res = reproduce.manoeuvres(tmp_path)
    verdicts = [s["verdict"] for s in res["statements"]]
    assert verdicts[:3] == ["agree"] * 3 and set(verdicts[3:]) == {"new result"}
    nominal, *stable = res["spiral"].values()
    # docs/manoeuvres.md (tests/test_spiral.py checks them against scipy): folds at
    # +-5.4036527 deg, the loop twice that; no loop beyond the pitchfork.
    assert [round(f["rudder_deg"], 6) for f in nominal["folds"]] == [-5.403653, 5.403653]
    assert nominal["loop_width_deg"] == pytest.approx(2 * 5.4036527, abs=1e-6)
    assert all(s["folds"] == [] and s["loop_width_deg"] == 0.0 for s in stable)
    # What stability costs in turning, and the pull-out's residual turn.
    tc = {k: t["tactical_diameter"] for k, t in res["turning_circle"].items()}
    assert tc["arm x2.2"] > 1.8 * tc["nominal"] and set(res["designs"]) == set(tc)
    v = rj.preset("cfd")
    (turn,) = [e for e in rj.find_equilibria(v, rj.thrust_for_speed(v, 1.5)) if e.stable and e.r < 0]
    pulls = list(res["pullout"].values())
    assert pulls[0]["residual_r"] == pytest.approx(turn.r, rel=1e-9) and all(p["straight"] for p in pulls[1:])
    names = [c["name"] for c in res["criteria"]["nominal"]]
    assert "initial turning (10 deg rudder)" in names and "stopping (track reach)" in names
    assert set(res["captions"]) == {"manoeuvre_spiral", "manoeuvre_turning", "manoeuvre_zigzag"}
    assert all((tmp_path / f"{stem}.png").stat().st_size > 10_000 for stem in res["captions"])
    json.dumps(res)  # cacheable


def test_trade_off_front_verdicts_are_computed(tmp_path):
    res = reproduce.trade_off_front(tmp_path, n=3)
    assert [s["verdict"] for s in res["statements"]] == ["agree", "new result", "new result"]
    arm = res["front"]["families"]["arm"]
    # Moving the rudders aft alone turns wider than the nominal rudder, and the more margin the wider.
    assert arm[0]["turning_diameter"] > res["nominal_turning_diameter"] and res["nominal_margin"] < 0
    assert arm[0]["turning_diameter"] < arm[-1]["turning_diameter"]
    assert f"{arm[0]['turning_diameter']:.2f} L" in res["statements"][0]["computed"]
    assert set(res["captions"]) == {"trade_off_front"} and (tmp_path / "trade_off_front.png").stat().st_size > 10_000
