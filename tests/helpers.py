import json
from pathlib import Path

import jax
import numpy as np

import remus_jax as rj
from remus_jax.cli import main


def vehicle_from_params(p, rudder=None):
    """A package vehicle with the totals `p` (a dict as in tests/reference.py)."""
    return rj.Vehicle.from_totals(rudder=rudder or rj.preset("cfd").rudder, **p)


def assert_trees_close(a, b, *, rtol=0.0, atol=0.0):
    """`a` and `b` are the same pytree (the same structure, static fields included, so a
    leaf missing from either fails) with every leaf equal within `rtol`, `atol`."""
    assert jax.tree.structure(a) == jax.tree.structure(b), (jax.tree.structure(a), jax.tree.structure(b))
    for (path, x), y in zip(jax.tree_util.tree_leaves_with_path(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=rtol, atol=atol,
                                   err_msg=jax.tree_util.keystr(path))


def run_cli(capsys, *argv):
    """`remus-jax ARGV` in this process: (exit status, stdout, stderr)."""
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def assert_one_line_error(rc, err, needle):
    """Exit status 2 and one line on stderr naming what is wrong, no traceback."""
    assert rc == 2
    assert err.startswith("remus-jax: error: ") and err.count("\n") == 1, err
    assert needle in err and "Traceback" not in err


def strict_json(text):
    """json.loads refusing the non-JSON constants NaN, Infinity and -Infinity (what a
    strict parser refuses): every --json output of the tests is read with it."""
    return json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(f"not JSON: {c}")))


def check_figures(d: dict, folder: Path) -> dict:
    """Every figure of the JSON `d` as PNG and SVG in `folder`, each with a caption;
    returns the captions."""
    figures, captions = d["figures"], d["captions"]
    stems = sorted({Path(f).stem for f in figures})
    assert sorted(captions) == stems and stems
    assert len(figures) == 2 * len(stems)
    for stem in stems:
        for ext in ("png", "svg"):
            f = Path(folder) / f"{stem}.{ext}"
            assert str(f) in figures and f.stat().st_size > 1000, f
        assert (Path(folder) / f"{stem}.svg").read_text().lstrip().startswith("<?xml")
        assert len(captions[stem]) > 40 and "\n" not in captions[stem]
    return captions


def check_wrote_lines(out: str, folder: Path, captions: dict) -> None:
    """The text output's one `wrote A.png, A.svg: caption` line per figure."""
    for stem, caption in captions.items():
        assert f"wrote {Path(folder) / stem}.png, {Path(folder) / stem}.svg: {caption}\n" in out + "\n", stem
