"""benchmarks/compile_profile.py sums the suite's compile profile (tests/conftest.py)."""

import importlib.util
import json
from pathlib import Path

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "compile_profile.py"
_spec = importlib.util.spec_from_file_location("compile_profile", _PATH)
compile_profile = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(compile_profile)


def test_the_profile_is_summed_by_program_file_and_test(tmp_path):
    rows = [
        {"test": "test_a.py::t1", "event": "trace", "seconds": 1.0, "program": "f"},
        {"test": "test_a.py::t1", "event": "compile", "seconds": 4.0, "program": "jit(f)"},
        {"test": "test_a.py::t2", "event": "compile", "seconds": 2.0, "program": "jit(f)"},
        {"test": "test_b.py::t3", "event": "lower", "seconds": 0.5, "program": "g"},
        {"test": "", "event": "cache_read", "seconds": 0.25, "program": "jit(g)"},
    ]
    (tmp_path / "compiles-1.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows[:3]))
    maps = [{"test": "test_b.py::t3", "event": "maps", "count": 700}, {"test": "test_b.py::t4", "event": "maps", "count": 650}]
    (tmp_path / "compiles-2.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows[3:] + maps) + "\n")
    s = compile_profile.summarise(compile_profile.load(str(tmp_path)))
    assert s["seconds"] == {"trace": 1.0, "compile": 6.0, "lower": 0.5, "cache_read": 0.25}
    assert s["counts"] == {"trace": 1, "compile": 2, "lower": 1, "cache_read": 1}
    f = s["programs"][0]
    assert (f["program"], f["seconds"], f["compile_s"], f["compiles"], f["traces"]) == ("f", 7.0, 6.0, 2, 1)
    g = s["programs"][1]
    assert (g["program"], g["seconds"], g["cache_reads"]) == ("g", 0.5, 1)
    assert s["files"][0] == {"file": "test_a.py", "seconds": 7.0}
    assert {"file": "(outside a test)", "seconds": 0.25} in s["files"]
    assert s["tests"][0] == {"test": "test_a.py::t1", "seconds": 5.0}
    assert s["max_memory_maps"] == {"compiles-2.jsonl": 700}


def test_an_empty_folder_is_refused(tmp_path):
    import pytest

    with pytest.raises(SystemExit, match="no compiles"):
        compile_profile.load(str(tmp_path))
