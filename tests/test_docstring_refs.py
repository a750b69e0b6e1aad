"""Every reference to a documentation page in the code (docstrings, other strings such as
--help texts, and comments) of remus_jax/, tests/, benchmarks/ and experiments/, and in
the text of README.md and docs/*.md, names a page that exists and, where it names a
section (`docs/theory.md, "The rudder split"`, `docs/usage.md#exit-statuses`) or an
equation (`docs/theory.md, Eq. 18`), one the page has; the files of the repository the
code cites (`tests/test_lanes.py`, `tests/test_x.py::test_y`) exist. Read from the
source (ast and tokenize), nothing imported."""

import ast
import io
import re
import tokenize
import unicodedata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The code searched (this file, whose strings are the test's own examples, aside).
CODE = sorted(p for d in ("remus_jax", "tests", "benchmarks", "experiments") for p in (ROOT / d).rglob("*.py")
              if p != Path(__file__).resolve())
TEXT = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]

#: `docs/PAGE.md`, optionally `#anchor`, then optionally a section in quotes or an
#: equation: `docs/theory.md, "Rudder deflection"`, `docs/theory.md ("Rudder deflection")`,
#: `docs/montecarlo.md, 'Monte Carlo under control'`, `docs/theory.md, Eq. 18`; a section
#: may wrap over lines. (A quote right after the name is no section: `docs/theory.md's`.)
REFERENCE = re.compile(
    r"""(?<![\w/.])docs/(?P<page>[\w/]+\.md)(?:\#(?P<anchor>[\w-]+))?"""
    r"""(?:\s*[,;:]?\s*\(?\s*(?<=[\s,;:(])(?:"(?P<dq>[^"]{1,120})"|'(?P<sq>[^']{1,120})'|(?P<eq>Eq\.\s*\d+)))?"""
)
#: A file of the repository, optionally with a function of it: `tests/test_lanes.py`,
#: `tests/test_x.py::test_y`. (A name in capitals is a placeholder: `experiments/NAME.py`.)
FILE = re.compile(r"(?<![\w/.])((?:tests|benchmarks|experiments|examples)/[\w/]+\.(?:py|toml|json))(?:::(\w+))?")
FENCE = re.compile(r"^```.*?^```[ \t]*$", flags=re.S | re.M)


def rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else str(path)


def code_texts(path: Path, *, prose_only: bool = False) -> list[tuple[int, str]]:
    """(first line, text) of every string literal of a Python file (docstrings, --help
    texts, f-string parts; with `prose_only` the docstrings only) and of every run of
    consecutive comment lines (joined line by line: a reference may wrap)."""
    source = path.read_text()
    tree = ast.parse(source)
    if prose_only:
        bodies = [n for n in ast.walk(tree) if isinstance(n, (ast.Module, ast.ClassDef, ast.FunctionDef,
                                                               ast.AsyncFunctionDef))]
        nodes = [n.body[0].value for n in bodies if ast.get_docstring(n, clean=False) is not None]
    else:
        nodes = [n for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)]
    texts = [(node.lineno, node.value) for node in nodes]
    run: list[str] = []
    start = last = 0
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type != tokenize.COMMENT:
            continue
        line = tok.start[0]
        if run and line != last + 1:
            texts.append((start, "\n".join(run)))
            run = []
        if not run:
            start = line
        run.append(tok.string.lstrip("#:").strip())
        last = line
    if run:
        texts.append((start, "\n".join(run)))
    return texts


def page_texts(path: Path) -> list[tuple[int, str]]:
    """The page's text, its code blocks blanked (their lines kept, so lines count true)."""
    return [(1, FENCE.sub(lambda m: "\n" * m[0].count("\n"), path.read_text()))]


def headings(page: Path) -> list[str]:
    """The page's headings (`#` lines outside code blocks)."""
    return [m[1].strip() for m in re.finditer(r"^#{1,6}\s+(.*)$", FENCE.sub("", page.read_text()), flags=re.M)]


def slug(heading: str) -> str:
    """The anchor MkDocs gives a heading (Python-Markdown's toc slugify)."""
    text = unicodedata.normalize("NFKD", heading).encode("ascii", "ignore").decode()
    return re.sub(r"[-\s]+", "-", re.sub(r"[^\w\s-]", "", text).strip().lower())


def names_section(cited: str, heading: str) -> bool:
    """`cited` is the heading, or the heading less its trailing parenthesis
    ("Rudder deflection" for "Rudder deflection (the control input; not in the paper)")."""
    return heading == cited or (heading.startswith(cited + " (") and heading.endswith(")"))


def problem(m: re.Match) -> str | None:
    """What is wrong with the reference `m`, or None."""
    page = ROOT / "docs" / m["page"]
    if not page.is_file():
        return "no such page"
    heads = headings(page)
    if m["anchor"] and m["anchor"] not in {slug(h) for h in heads}:
        return f"no heading with the anchor #{m['anchor']}"
    section = " ".join((m["dq"] or m["sq"] or "").split())
    if section and not any(names_section(section, h) for h in heads):
        return f"no section {section!r} (its headings: {heads})"
    if m["eq"] and not re.search(re.escape(m["eq"]).replace(r"\ ", r"\s*") + r"(?!\d)", page.read_text()):
        return f"no {m['eq']} on the page"
    return None


def references(path: Path):
    """(file:line, the reference as cited, what is wrong or None) for each reference."""
    texts = page_texts(path) if path.suffix == ".md" else code_texts(path)
    for line, text in texts:
        for m in REFERENCE.finditer(text):
            yield f"{rel(path)}:{line + text.count(chr(10), 0, m.start())}", " ".join(m[0].split()), problem(m)


def test_the_reference_pattern_reads_every_form():
    text = ('(docs/theory.md, "The rudder split") docs/usage.md#exit-statuses docs/x.md '
            "(docs/montecarlo.md, 'Monte Carlo under control') docs/theory.md, Eq. 18 docs/theory.md's")
    found = [(m["page"], m["anchor"], m["dq"] or m["sq"], m["eq"]) for m in REFERENCE.finditer(text)]
    assert found == [("theory.md", None, "The rudder split", None), ("usage.md", "exit-statuses", None, None),
                     ("x.md", None, None, None), ("montecarlo.md", None, "Monte Carlo under control", None),
                     ("theory.md", None, None, "Eq. 18"), ("theory.md", None, None, None)]
    problems = [problem(m) for m in REFERENCE.finditer(text)]
    assert problems[0] is None and problems[1] is None and problems[3] is None and problems[4] is None
    assert problems[2] == "no such page"
    assert [problem(m) for m in REFERENCE.finditer('docs/theory.md, "Rudders" docs/usage.md#nope '
                                                  "docs/theory.md, Eq. 99")] == [
        "no section 'Rudders' (its headings: " + str(headings(ROOT / "docs" / "theory.md")) + ")",
        "no heading with the anchor #nope", "no Eq. 99 on the page"]


def test_comment_runs_are_joined_and_strings_read(tmp_path):
    f = tmp_path / "m.py"
    f.write_text('"""See docs/usage.md,\n    "Exit statuses"."""\n# (docs/usage.md,\n# "Vehicle files (TOML)").\nx = 1\n')
    assert code_texts(f) == [(1, 'See docs/usage.md,\n    "Exit statuses".'), (3, '(docs/usage.md,\n"Vehicle files (TOML)").')]
    assert [(where, cited, why) for where, cited, why in references(f)] == [
        (f"{f}:1", 'docs/usage.md, "Exit statuses"', None), (f"{f}:3", 'docs/usage.md, "Vehicle files (TOML)"', None)]


def test_sections_and_anchors():
    assert names_section("Rudder deflection", "Rudder deflection (the control input; not in the paper)")
    assert not names_section("Rudder", "Rudder deflection (the control input; not in the paper)")
    assert slug("Vehicle files (TOML)") == "vehicle-files-toml"
    assert slug("IMO MSC.137(76), by analogy") == "imo-msc13776-by-analogy"


@pytest.mark.parametrize("path", CODE + TEXT, ids=rel)
def test_every_docs_reference_resolves(path):
    broken = [f"{where}: {cited!r}: {why}" for where, cited, why in references(path) if why]
    assert not broken, "\n".join(broken)


def test_the_references_are_found():
    """The search sees the code's references (so a pattern that matched nothing would fail)."""
    cited = [(where, cited) for path in CODE if rel(path).startswith("remus_jax/")
             for where, cited, _ in references(path)]
    assert sum(1 for _, c in cited if '"' in c) > 20 and sum(1 for _, c in cited if "Eq." in c) >= 1


@pytest.mark.parametrize("path", CODE, ids=rel)
def test_every_cited_file_exists(path):
    missing = []
    for line, text in code_texts(path):
        for m in FILE.finditer(text):
            f = ROOT / m[1]
            if Path(m[1]).stem.isupper():
                continue
            if not f.is_file() or (m[2] and f"def {m[2]}(" not in f.read_text()):
                missing.append(f"{rel(path)}:{line + text.count(chr(10), 0, m.start())}: {m[0]}")
    assert not missing, "\n".join(missing)


def test_the_file_pattern_reads_a_function_and_skips_a_placeholder():
    found = [(m[1], m[2]) for m in FILE.finditer("tests/test_lanes.py::test_x, experiments/NAME.py, "
                                                 "remus_jax/tests/a.py, benchmarks/portrait.py")]
    assert found == [("tests/test_lanes.py", "test_x"), ("experiments/NAME.py", None), ("benchmarks/portrait.py", None)]


@pytest.mark.parametrize("path", CODE, ids=rel)
def test_no_file_outside_the_repository_is_cited(path):
    """Docstrings and comments cite the model from docs/theory.md, not from a notes file
    beside the repository."""
    text = " ".join(t for _, t in code_texts(path, prose_only=True))
    assert "MODEL.md" not in text and "../shared/" not in text, rel(path)
