"""The sample outputs of README.md and docs/*.md are what the commands print.

Every ```text block holding `$ remus-jax ...` lines is read: each command (a line ending
in a backslash continues on the next), then the lines up to the next `$ ` line are its
output. A block that shows output is compared with the command's stdout, run in-process
(`remus_jax.cli.main`) in an empty folder (so `--out DIR` writes where the README says):
line for line, the text exactly and each number within a stated tolerance (below). A
block of commands alone shows how to call them, not what they print: each command must
run and exit with status 0. A command that reads a file an earlier ```python block of
the page writes runs after that block (run as it is written). Commands too long for the test suite are skipped, each with
its reason (`SLOW`); smaller runs of them are tested elsewhere.

Numbers: a printed number stands for the exact value rounded to its last printed digit,
and the values a command computes on two CPUs differ by at most the computation's
tolerance. So two printed numbers a, b agree when |a - b| <= rtol |b| + (ua + ub) / 2,
ua and ub the units of their last printed digits, and rtol the command's (`RTOL`): 1e-9
for the equilibria, the eigenvalues and the designs (Newton's method and the KKT systems
converge to 1e-10 and better, far below the 6 or 7 digits printed, so there the rule
allows a rounding flip of the last digit and nothing more; a number that moved by one
unit of its last digit cannot be told from such a flip, two units can). An integer (no
decimal point) must be equal.
"""

import re
import shlex
from pathlib import Path

import pytest

from remus_jax.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: Commands not run here (a prefix of the command line as the README shows it): why.
SLOW = {
    "remus-jax portrait --preset cfd --n 10000": "10^4 states over 100 s and five figures with their captions: about "
    "a minute on a 2-core machine; tests/test_portrait.py and tests/test_cli.py run portraits of 64 to 300 states",
    "remus-jax montecarlo --preset cfd --samples 100000": "10^5 samples over 300 s for two designs: minutes; "
    "tests/test_montecarlo.py, tests/test_store.py and tests/test_cli.py run small Monte Carlo studies",
    "remus-jax codesign --samples 256 --steps 60": "three gradient runs of 60 steps over 256 closed loops: minutes; "
    "tests/test_codesign.py runs the co-design on a few samples and steps",
}

#: Commands whose sample shows an exit status other than 0 (docs/usage.md, "Exit statuses").
EXIT = {"remus-jax design --preset cfd --margin 0.05 --max-turning-diameter 1": 1}  # infeasible, shown as such

#: The relative tolerance of each command's numbers (the module docstring).
RTOL = {"analyse": 1e-9, "design": 1e-9}
DEFAULT_RTOL = 1e-9

_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _blocks(path):
    """The ```text blocks of `path` that hold `$ remus-jax` commands: (first line number,
    [(command, [output lines])])."""
    lines = path.read_text().splitlines()
    found, i = [], 0
    while i < len(lines):
        if lines[i].strip() != "```text":
            i += 1
            continue
        start, i = i + 2, i + 1
        body = []
        while i < len(lines) and lines[i].strip() != "```":
            body.append(lines[i])
            i += 1
        i += 1
        runs, k = [], 0
        while k < len(body):
            if not body[k].startswith("$ remus-jax"):
                k += 1
                continue
            command = body[k][2:]
            while command.endswith("\\") and k + 1 < len(body):
                k += 1
                command = command[:-1].rstrip() + " " + body[k].strip()
            k += 1
            output = []
            while k < len(body) and not body[k].startswith("$ "):
                output.append(body[k])
                k += 1
            while output and not output[-1].strip():
                output.pop()
            runs.append((command, output))
        if runs:
            found.append((start, runs))
    return found


def _writes(command: str) -> str | None:
    """What `command` writes (its `--out` path), or None."""
    argv = shlex.split(command)
    return argv[argv.index("--out") + 1] if "--out" in argv[:-1] else None


def _setup(command: str, earlier: list[str]) -> list[str]:
    """The commands shown earlier on the page that write what `command` reads (a token of it
    is their `--out` path, or a path inside it), each after its own: run first, in the same
    folder, as a reader of the page runs them in order."""
    for before in reversed(earlier):
        out = _writes(before)
        if out and any(t == out or t.startswith(out.rstrip("/") + "/") for t in shlex.split(command)[1:]):
            i = earlier.index(before)
            return _setup(before, earlier[:i]) + [before]
    return []


def _python_blocks(path) -> list[tuple[int, str]]:
    """The ```python blocks of `path`: (first line number, code)."""
    out, lines, i = [], path.read_text().splitlines(), 0
    while i < len(lines):
        if lines[i].strip() == "```python":
            start, i, body = i + 2, i + 1, []
            while i < len(lines) and lines[i].strip() != "```":
                body.append(lines[i])
                i += 1
            out.append((start, "\n".join(body)))
        i += 1
    return out


def _python_setup(command: str, page, line: int) -> list[tuple[str, str]]:
    """The ```python blocks shown before `line` on `page` that write a file `command`
    reads (they name it as a string literal and write it: `savetxt`, `to_csv`,
    `to_netcdf`, ...): `("python", code)`, run first, as a reader of the page runs them."""
    out = []
    for start, code in _python_blocks(page):
        if start < line and any(f'"{t}"' in code and re.search(r"savetxt|to_csv|to_netcdf|to_zarr|write", code)
                                for t in shlex.split(command)[1:]):
            out.append(("python", code))
    return out


def _cases():
    cases = []
    for page in PAGES:
        earlier = []
        for line, runs in _blocks(page):
            shows_output = any(out for _, out in runs)
            for command, output in runs:
                name = f"{page.relative_to(ROOT)}:{command.split()[1]}"
                slow = next((why for prefix, why in SLOW.items() if command.startswith(prefix)), None)
                marks = [pytest.mark.skip(reason=f"not run here: {slow}")] if slow else []
                cases.append(pytest.param(command, output if shows_output else None,
                                          _python_setup(command, page, line) + _setup(command, earlier),
                                          id=name, marks=marks))
                earlier.append(command)
    return cases


def _unit(token: str) -> float:
    """The unit of the last printed digit of a number token; 0 for an integer (exact)."""
    mantissa, _, exponent = token.lower().partition("e")
    if "." not in mantissa:
        return 0.0 if not exponent else 10.0 ** int(exponent)
    decimals = len(mantissa.split(".")[1])
    return 10.0 ** (int(exponent or 0) - decimals)


def _same_line(got: str, want: str, rtol: float) -> bool:
    """`got` and `want` are the same text with the same numbers to `rtol` (module docstring)."""
    if _NUMBER.split(got) != _NUMBER.split(want):
        return False
    for a, b in zip(_NUMBER.findall(got), _NUMBER.findall(want)):
        if abs(float(a) - float(b)) > rtol * abs(float(b)) + (_unit(a) + _unit(b)) / 2:
            return False
    return True


def test_the_pages_show_commands_with_their_output():
    cases = _cases()
    assert any(p.values[1] for p in cases), "no sample output found in README.md"
    assert {"analyse", "design"} <= {p.values[0].split()[1] for p in cases if p.values[1]}


def test_numbers_are_compared_to_the_last_printed_digit():
    assert _same_line("margin achieved 0.05", "margin achieved 0.05", 1e-9)
    assert _same_line("area x1.410897 (0.00938246 m^2)", "area x1.410896 (0.00938246 m^2)", 1e-9)  # a rounding flip
    assert not _same_line("area x1.410898", "area x1.410896", 1e-9)
    assert not _same_line("at 401 arm factors", "at 400 arm factors", 1e-9)  # integers are exact
    assert _same_line("G + J -1.122177e+00", "G + J -1.122178e+00", 1e-9)
    # One unit of the last digit cannot be told from a rounding flip (17.7499 and 17.7501
    # computed on two CPUs); two units can.
    assert _same_line("median 17.8 s", "median 17.7 s", 1e-9) and not _same_line("median 17.9 s", "median 17.7 s", 1e-9)
    assert _same_line("settled after 17.70004 s", "settled after 17.70001 s", 2e-6)  # an integration's rtol
    assert not _same_line("feasible, converged", "INFEASIBLE, converged", 1e-9)


def test_a_file_an_earlier_python_block_writes_is_made_by_it_first(tmp_path):
    page = tmp_path / "page.md"
    page.write_text('```python\nimport numpy as np\nnp.savetxt("run6.csv", [1.0])\n```\n\n```python\nx = 1\n```\n'
                    "\n```text\n$ remus-jax identify run6.csv\n```\n")
    assert _python_setup("remus-jax identify run6.csv", page, 10) == [
        ("python", 'import numpy as np\nnp.savetxt("run6.csv", [1.0])')]
    assert _python_setup("remus-jax identify run6.csv", page, 2) == []  # only blocks shown before it
    assert _python_setup("remus-jax identify other.csv", page, 10) == []


def test_a_command_reading_what_an_earlier_one_wrote_runs_after_it():
    earlier = ["remus-jax simulate --t1 40 --out run.csv", "remus-jax template --out my.toml",
               "remus-jax identify run.csv --out fit"]
    assert _setup("remus-jax analyse --vehicle fit/vehicle.toml", earlier) == [earlier[0], earlier[2]]
    assert _setup("remus-jax analyse --vehicle my.toml", earlier) == [earlier[1]]
    assert _setup("remus-jax analyse --preset cfd", earlier) == []


@pytest.mark.parametrize("command, expected, setup", _cases())
def test_the_sample_output_is_what_the_command_prints(command, expected, setup, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # `--out DIR` as the README names it, written here
    for before in setup:  # what it reads, written by the commands (or Python) shown before it
        if isinstance(before, tuple):  # a page's ```python block that writes it
            exec(compile(before[1], f"<{command}: the page's Python before it>", "exec"), {})
        else:
            assert main(shlex.split(before)[1:]) == 0, f"{before} (run before {command})"
        capsys.readouterr()
    argv = shlex.split(command)[1:]
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == EXIT.get(command, 0), f"{command}: exit status {rc}\n{captured.err}"
    if expected is None:  # a block of commands alone: it runs, that is all it shows
        return
    got = captured.out.rstrip("\n").splitlines()
    rtol = RTOL.get(argv[0], DEFAULT_RTOL)
    differ = [f"line {i + 1}:\n  README: {w!r}\n  prints: {g!r}"
              for i, (g, w) in enumerate(zip(got, expected)) if not _same_line(g, w, rtol)]
    assert len(got) == len(expected) and not differ, (
        f"{command}: the sample output is not what it prints ({len(expected)} lines shown, {len(got)} printed)\n"
        + "\n".join(differ) + "\n--- it prints:\n" + "\n".join(got))
