"""The documentation: the site builds without a warning (`mkdocs build --strict`), every
Python block of README.md and docs/*.md runs as written, and the names the pages cite
exist."""

import importlib
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import remus_jax as rj

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: A page whose Python blocks build on each other says so with this sentence; its blocks
#: run in order in one namespace. On every other page each block runs on its own.
CONTINUED = "The Python blocks on this page continue each other"
X64 = 'jax.config.update("jax_enable_x64", True)'
FENCE = re.compile(r"^```(\S*)[^\n]*\n(.*?)^```[ \t]*$", flags=re.S | re.M)
LANGUAGES = {"python", "text", "bash", "toml", "json"}


def rel(page: Path) -> str:
    return page.relative_to(ROOT).as_posix()


def continued(page: Path) -> bool:
    """Whether the page says that its Python blocks continue each other."""
    return CONTINUED in " ".join(page.read_text().split())


@pytest.mark.parametrize("page", [p for p in PAGES if continued(p)], ids=rel)
def test_a_page_whose_blocks_continue_each_other_says_so_first(page):
    """The statement is the first thing under the title (a note), not inside a paragraph
    a reader may skip before copying a block."""
    lines = page.read_text().splitlines()
    assert lines[0].startswith("# ")
    first = next(line for line in lines[1:] if line.strip())
    assert first.startswith("!!! note") and CONTINUED in first, f"{rel(page)}: {first!r}"


def python_blocks(page: Path) -> list[str]:
    return [body for lang, body in FENCE.findall(page.read_text()) if lang == "python"]


PYTHON_PAGES = [p for p in PAGES if python_blocks(p)]


def test_the_pages_with_python_blocks_are_found():
    names = {rel(p) for p in PYTHON_PAGES}
    assert {"README.md", "docs/usage.md", "docs/tutorial.md", "docs/portraits.md", "docs/montecarlo.md",
            "docs/design.md", "docs/continuation.md"} <= names


@pytest.mark.parametrize("page", PAGES, ids=rel)
def test_every_fence_names_its_language(page):
    """Python is ```python, output and shell sessions ```text (or bash, toml, json)."""
    opened = re.findall(r"^```(.*)$", page.read_text(), flags=re.M)
    openers = opened[::2]  # fences alternate: opener, closer
    assert len(opened) % 2 == 0, f"{rel(page)}: an unclosed fence"
    assert all(o.strip() in LANGUAGES for o in openers), f"{rel(page)}: fences {openers}"
    assert all(c.strip() == "" for c in opened[1::2]), f"{rel(page)}: a closing fence with a language"


def leading_setup(block: str) -> list[str]:
    """The block's lines up to its first statement that is neither an import nor a
    `jax.config.update` (comments and blank lines skipped)."""
    lines = []
    for line in block.splitlines():
        code = line.split("#", 1)[0].strip()
        if not code:
            continue
        if not (code.startswith(("import ", "from ")) or code.startswith("jax.config.update(")):
            break
        lines.append(code)
    return lines


@pytest.mark.parametrize("page", PYTHON_PAGES, ids=rel)
def test_each_block_begins_with_its_imports_and_float64(page):
    """Every block that runs on its own (or the first block of a page whose blocks
    continue each other) imports jax and enables float64 before anything else."""
    blocks = python_blocks(page)
    starts = blocks[:1] if continued(page) else blocks
    for i, block in enumerate(starts):
        setup = leading_setup(block)
        assert "import jax" in setup and X64 in setup, f"{rel(page)}, block {i + 1}: begins {setup}"


@pytest.mark.parametrize("page", PAGES, ids=rel)
def test_no_python_store_is_in_a_folder_the_page_gives_the_cli(page):
    """A store written by the page's Python would make its `remus-jax ... --out DIR`
    refuse the folder (a store of another configuration), so the two never share one."""
    text = page.read_text()
    stores = {Path(s).parts[0] for b in python_blocks(page) for s in re.findall(r"store=\"([^\"]+)\"", b)}
    outs = set(re.findall(r"--out (\S+)", text))
    assert not stores & outs, f"{rel(page)}: {sorted(stores & outs)}"


def run_block(block: str, name: str, ns: dict):
    if "jax_num_cpu_devices" in block:
        # Configures the devices, so it must be the start of a program: a fresh interpreter.
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        p = subprocess.run([sys.executable, "-c", block], capture_output=True, text=True, env=env, timeout=120)
        assert p.returncode == 0, f"{name}:\n{p.stderr}"
        return
    exec(compile(block, name, "exec"), ns)  # noqa: S102 - our own documentation


def check_tutorial(ns: dict, blocks: list[str], tmp_path: Path):
    """The tutorial's statements about its own results; then its Monte Carlo block once
    more, which must read both runs back from their stores."""
    runs = ns["runs"]
    assert 350 < runs["optimised"].summary()["final_x"]["mean"] < 450  # "about 400 m along the track"
    nominal = runs["nominal"].summary()
    assert 130 < nominal["distance_from_start"]["mean"] < 170  # "about 150 m from its start"
    assert nominal["water_distance"]["quantiles"]["0.95"] < 10  # "in the water within about 10 m"
    assert np.hypot(*nominal["mean_final_position"]) < 20  # "a few metres"
    assert 440 < runs["optimised"].summary()["water_distance"]["mean"] < 450  # "about 449 m"
    mc_block = next(b for b in blocks if "run_montecarlo" in b)
    exec(compile(mc_block, "docs/tutorial.md", "exec"), ns)  # noqa: S102
    assert all(r.resumed_chunks == 1 for r in ns["runs"].values())  # its one chunk read back
    assert (tmp_path / "mc" / "tracks.png").stat().st_size > 1000


CHECKS = {"docs/tutorial.md": check_tutorial}


# Sections whose blocks another test runs, checking the numbers the text states: run
# there only (each compiles several manoeuvre programs, or the continuation's march):
# page -> (the section's heading, the next one). docs/manoeuvres.md: tests/test_manoeuvre.py;
# docs/continuation.md (its one block, under the title): tests/test_continuation.py.
RUN_ELSEWHERE = {"docs/manoeuvres.md": ("\n## Manoeuvres by simulation\n", "\n## On the command line\n"),
                 "docs/continuation.md": ("# Continuation of equilibria\n", "\n## The method\n")}


def run_elsewhere(page) -> set[str]:
    if rel(page) not in RUN_ELSEWHERE:
        return set()
    first, nxt = RUN_ELSEWHERE[rel(page)]
    text = page.read_text()
    assert first in text and nxt in text, f"{rel(page)}: the section run by another test moved"
    return set(re.findall(r"```python\n(.*?)```", text.split(first, 1)[1].split(nxt, 1)[0], flags=re.S))


@pytest.mark.parametrize("page", PYTHON_PAGES, ids=rel)
def test_the_python_blocks_run_as_written(page, tmp_path, monkeypatch):
    """A page whose blocks continue each other runs them in order in one namespace, in
    one folder; on any other page each block runs in a fresh namespace and its own empty
    folder (except the blocks of a section in RUN_ELSEWHERE)."""
    blocks = python_blocks(page)
    name = rel(page)
    elsewhere = run_elsewhere(page)
    assert elsewhere <= set(blocks)
    if continued(page):
        assert not elsewhere
        monkeypatch.chdir(tmp_path)
        ns: dict = {"__name__": "__main__"}
        for block in blocks:
            run_block(block, name, ns)
        if name in CHECKS:
            CHECKS[name](ns, blocks, tmp_path)
    else:
        assert name not in CHECKS
        for i, block in enumerate(blocks):
            if block in elsewhere:
                continue
            folder = tmp_path / f"block{i + 1}"
            folder.mkdir()
            monkeypatch.chdir(folder)
            run_block(block, f"{name}, block {i + 1}", {"__name__": "__main__"})


def resolves(dotted: str) -> bool:
    """Whether `remus_jax.a.b...` names a module or an attribute of one."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return False
        return True
    return False


#: Pages whose text this file owns (docs/performance.md is rendered from the benchmarks).
TEXT_PAGES = [p for p in PAGES if p.name != "performance.md"]


@pytest.mark.parametrize("page", TEXT_PAGES, ids=rel)
def test_every_cited_name_exists(page):
    """`rj.name` (a name of the flat API), `remus_jax.name` and `remus_jax.module` in the
    text name something real (no name from before the redesign), the files and tests it
    cites exist, and no page cites a file outside the repository."""
    text = page.read_text()
    assert "MODEL.md" not in text
    stale = []
    for m in re.finditer(r"(?<![\w.])rj\.([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*)", text):
        # `rj.` is `import remus_jax as rj`: its first name must be in the flat API or one of
        # its public submodules (`rj.results`, `rj.tables`, ...).
        first = m.group(1).split(".")[0]
        if (first not in rj.__all__ and first not in rj._SUBMODULES) or not resolves("remus_jax." + m.group(1)):
            stale.append("rj." + m.group(1))
    for m in re.finditer(r"(?<![\w.])remus_jax(?:\.[A-Za-z_]\w*)+(?![\w/*-])", text):
        if not resolves(m.group(0)):
            stale.append(m.group(0))
    for m in re.finditer(r"(?<![\w/])((?:tests|experiments|benchmarks|examples)/[\w/]+\.(?:py|toml))(?:::(\w+))?", text):
        f = ROOT / m.group(1)
        if not f.is_file() or (m.group(2) and f"def {m.group(2)}(" not in f.read_text()):
            stale.append(m.group(0))
    assert not stale, f"{rel(page)}: {sorted(set(stale))}"


def module_files() -> set[str]:
    return {p.relative_to(ROOT).as_posix() for p in (ROOT / "remus_jax").rglob("*.py")}


def test_the_readme_layout_is_the_package():
    """README's Layout lists every top-level module and subpackage of remus_jax, and
    nothing else."""
    layout = ROOT.joinpath("README.md").read_text().split("## Layout", 1)[1]
    listed = set(re.findall(r"^      (\S+)", layout, flags=re.M))
    top = {p.name + ("/" if p.is_dir() else "") for p in (ROOT / "remus_jax").iterdir()
           if p.name != "__pycache__" and (p.is_dir() or p.suffix == ".py")}
    assert listed == top


def test_the_architecture_page_maps_every_module():
    """docs/architecture.md names every module file of the package, and only real ones."""
    text = ROOT.joinpath("docs", "architecture.md").read_text()
    named = set(re.findall(r"`(remus_jax/[\w/]+\.py)`", text))
    assert named == module_files()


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
    assert (tmp_path / "site" / "architecture" / "index.html").exists()
