"""The benchmark numbers in the Markdown are the ones in docs/benchmarks/*.json.

No benchmark runs here: the JSON files are checked for their metadata, and
`benchmarks/render.py` (imported by path) regenerates the pages in memory and must find
nothing to change.
"""

import datetime
import importlib.util
import json
import re
import shutil
from pathlib import Path

import pytest
from helpers import strict_json

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "docs" / "benchmarks"


def _module(name):
    spec = importlib.util.spec_from_file_location(f"_bench_{name}", ROOT / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


render = _module("render")
common = _module("_common")
FILES = sorted(BENCH.glob("*.json"))


def test_every_table_has_its_json_file():
    assert {p.stem for p in FILES} >= set(render.BLOCKS)


def test_the_markdown_matches_the_json():
    problems = render.render(ROOT, check=True)
    assert not problems, "stale benchmark numbers; run `python benchmarks/render.py`:\n" + "\n".join(problems)


def test_every_table_is_on_the_performance_page():
    text = (ROOT / "docs" / "performance.md").read_text()
    for name in render.BLOCKS:
        assert f"<!-- BEGIN bench:{name} -->" in text


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_each_json_says_when_where_and_with_what_it_was_measured(path):
    doc = strict_json(path.read_text())
    assert set(common.TOP_KEYS) <= set(doc)
    assert doc["benchmark"] == path.stem and doc["schema"] == common.SCHEMA
    meta = doc["meta"]
    assert set(common.META_KEYS) <= set(meta)
    datetime.datetime.fromisoformat(meta["date"])
    assert meta["cpu"] and meta["cpu_count"] >= 1
    assert meta["devices"]["count"] >= 1 and meta["devices"]["platform"]
    assert set(common.PACKAGES) | {"remus_jax"} <= set(meta["versions"])
    assert {"commit", "dirty"} <= set(meta["git"])
    assert doc["sizes"] and doc["timings"]
    for name, t in doc["timings"].items():
        assert set(common.TIMING_KEYS) <= set(t), name
        assert len(t["wall_s"]) == t["repeats"] >= 1, name  # every repeat kept
        assert t["min_s"] == min(t["wall_s"]) and t["max_s"] == max(t["wall_s"]), name
        assert t["min_s"] <= t["median_s"] <= t["max_s"], name
        assert t["per_s"]["median"] == pytest.approx(t["items"] / t["median_s"]), name


def test_ratios_compare_timings_on_the_same_devices():
    """Each ratio of portrait.json is the ratio of its two medians, on equal device counts."""
    doc = strict_json((BENCH / "portrait.json").read_text())
    t = doc["timings"]
    pairs = {"remus_jax_vs_plain_vmap": ("remus_jax", "plain_vmap"),
             "remus_jax_vs_no_tail": ("remus_jax", "remus_jax_no_tail")}
    if "plain_vmap_1_device" in t:
        pairs["remus_jax_vs_plain_vmap_1_device"] = ("remus_jax_1_device", "plain_vmap_1_device")
    assert t["plain_vmap"]["devices"] == t["remus_jax"]["devices"] == doc["meta"]["devices"]["count"]
    for key, (a, b) in pairs.items():
        assert t[a]["devices"] == t[b]["devices"]
        assert doc["results"]["ratios"][key] == pytest.approx(t[a]["per_s"]["median"] / t[b]["per_s"]["median"])


def test_check_mode_finds_a_changed_number(tmp_path):
    (tmp_path / "docs").mkdir()
    shutil.copytree(BENCH, tmp_path / "docs" / "benchmarks")
    shutil.copy(ROOT / "README.md", tmp_path / "README.md")
    shutil.copy(ROOT / "docs" / "performance.md", tmp_path / "docs" / "performance.md")
    assert render.main(["--check", "--root", str(tmp_path)]) == 0
    path = tmp_path / "docs" / "benchmarks" / "portrait.json"
    doc = strict_json(path.read_text())
    doc["timings"]["remus_jax"]["per_s"]["median"] *= 2
    path.write_text(json.dumps(doc))
    problems = render.render(tmp_path, check=True)
    assert {p.splitlines()[0].split()[1] for p in problems} == {"README.md", "docs/performance.md"}
    assert render.main(["--check", "--root", str(tmp_path)]) == 1
    assert render.main(["--root", str(tmp_path)]) == 0  # rewrites
    assert render.render(tmp_path, check=True) == []


def test_unknown_markers_are_refused():
    with pytest.raises(render.RenderError, match="unknown number"):
        render.render_text("a <!-- bench:portrait.nonsense -->1<!-- /bench -->", render.load())
    with pytest.raises(render.RenderError, match="unbalanced"):
        render.render_text("<!-- BEGIN bench:portrait -->\n", render.load())
    with pytest.raises(render.RenderError, match="starts the line"):  # it would split the paragraph
        render.render_text("a sentence with\n<!-- bench:portrait.err -->1<!-- /bench --> in it", render.load())


RATE = re.compile(r"\d[\d,.]*\s*(trajectories|designs|samples)/s")


@pytest.mark.parametrize("path", render.markdown_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_hand_typed_rates(path):
    """Outside the markers, a page quotes no rate (targets, said to be targets, aside)."""
    text = render.INLINE_RE.sub("", render.BLOCK_RE.sub("", path.read_text()))
    typed = [line for line in text.splitlines() if RATE.search(line) and "target" not in line]
    assert not typed
