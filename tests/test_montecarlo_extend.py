"""Monte Carlo stores at scale and over time: extending a finished run with more samples
(bitwise those of a fresh run), opening a store in a time independent of its size, the
memory a run needs checked before anything is allocated, progress from the start and by
samples, and `resumed_chunks` meaning the same in Python and in the JSON."""

import json

import numpy as np
import pytest
import zarr

import remus_jax as rj
from remus_jax._montecarlo import _runner
from remus_jax._montecarlo._statistics import FIELDS
from remus_jax._montecarlo._store import MonteCarloStore

from helpers import assert_one_line_error, run_cli

T = 3.91 * 1.5**2
# tests/test_store.py's settings (one compiled group solver for all): groups of 4.
KW = dict(horizon=30.0, n_times=31, seed=5, group=4, keep_tracks=2)


def strict_json(text: str):
    """JSON as RFC 8259 has it: a bare NaN or Infinity is an error."""
    return json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))


def assert_same(a, b, n=None):
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name)[:n], getattr(b, name)[:n], err_msg=name)  # bitwise


def test_extending_8_to_16_samples_gives_bitwise_a_fresh_run_of_16(cfd, tmp_path):
    # (A chunk the old run left partly filled: the command line's test below, 12 -> 20.)
    chunk, n1, n2 = 4, 8, 16
    kw = dict(KW, chunk=chunk)
    path = tmp_path / "run.zarr"
    small = rj.run_montecarlo(cfd, T, n1, store=path, **kw)
    before = {name: np.asarray(zarr.open_group(str(path), mode="r")[name][...]) for name in FIELDS}
    grown = rj.run_montecarlo(cfd, T, n2, store=path, **kw)
    fresh = rj.run_montecarlo(cfd, T, n2, **kw)
    assert_same(grown, fresh)
    np.testing.assert_array_equal(grown.tracks, fresh.tracks)
    for name in FIELDS:  # the stored samples are kept, bitwise
        np.testing.assert_array_equal(getattr(grown, name)[:n1], before[name], err_msg=name)
    assert_same(grown, small, n1)
    assert grown.resumed_chunks == n1 // chunk  # the finished chunks were read back, not computed
    # The store's metadata say what it holds and what it held.
    assert grown.config["samples"] == n2 and grown.config["extended_from"] == [{"samples": n1, "group": 4,
                                                                                 "chunk": chunk}]
    ds = zarr.open_group(str(path), mode="r")
    assert json.loads(ds.attrs["config"]) == grown.config and ds["final_x"].shape == (n2,)
    loaded = rj.load_montecarlo(path)  # verified chunk by chunk
    assert_same(loaded, fresh)
    assert loaded.config == grown.config and loaded.resumed_chunks == -(-n2 // chunk)
    again = rj.run_montecarlo(cfd, T, n2, store=path, **kw)  # the extended store resumes
    assert again.resumed_chunks == -(-n2 // chunk) and again.recomputed_chunks == ()
    assert_same(again, fresh)


def test_a_store_smaller_than_a_group_is_extended_in_the_groups_of_the_larger_run(cfd, tmp_path):
    # The default group (2048) and chunk: 8 samples are one group of 8, 16 one of 16; the
    # store is rewritten in chunks of 16 and the 8 stored samples kept.
    kw = dict(horizon=30.0, n_times=31, seed=5)
    path = tmp_path / "run.zarr"
    small = rj.run_montecarlo(cfd, T, 8, store=path, **kw)
    grown = rj.run_montecarlo(cfd, T, 16, store=path, **kw)
    assert (grown.config["group"], grown.config["chunk"]) == (16, 16)
    assert grown.config["extended_from"] == [{"samples": 8, "group": 8, "chunk": 8}]
    assert_same(grown, small, 8)
    assert_same(grown, rj.run_montecarlo(cfd, T, 16, **kw))  # (Lanes: every sample its own steps)
    assert_same(rj.load_montecarlo(path), grown)


def test_a_changed_configuration_or_fewer_samples_are_refused_naming_why(cfd, tmp_path):
    path = tmp_path / "run.zarr"
    kw = dict(KW, chunk=4)
    rj.run_montecarlo(cfd, T, 8, store=path, **kw)
    with pytest.raises(rj.StoreError, match=r"another configuration \(differs in: seed\)"):
        rj.run_montecarlo(cfd, T, 16, store=path, **dict(kw, seed=6))
    with pytest.raises(rj.StoreError, match=r"another configuration \(differs in: current_speed_dist\)"):
        rj.run_montecarlo(cfd, T, 16, store=path, speed=rj.Rayleigh(0.4), **kw)
    with pytest.raises(rj.StoreError, match=r"differs in: group"):  # (the samples would be grouped otherwise)
        rj.run_montecarlo(cfd, T, 16, store=path, **dict(kw, group=8, chunk=8))
    with pytest.raises(rj.StoreError, match=r"holds a Monte Carlo run of 8 samples, more than the 4 asked for"):
        rj.run_montecarlo(cfd, T, 4, store=path, **kw)
    assert json.loads(zarr.open_group(str(path), mode="r").attrs["config"])["samples"] == 8  # untouched


def test_the_cli_extends_a_finished_run_and_reports_progress_by_samples(capsys, tmp_path):
    # 12 samples in chunks of 8 (groups of 4), then 20: the command line's own defaults
    # otherwise (tests/test_cli.py compiles the same programs).
    common = ["montecarlo", "--group", "4", "--chunk", "8", "--horizon", "30", "--json"]
    rc, out, err = run_cli(capsys, *common, "--samples", "12", "--out", str(tmp_path / "mc"))
    assert rc == 0, err
    first = strict_json(out)["designs"]["nominal"]
    lines = err.splitlines()
    # Progress from the start: what it does, before the first chunk (and its compilation).
    start = next(i for i, line in enumerate(lines) if "nominal: starting: 2 chunk(s)" in line)
    assert "a new store" in lines[start] and all("[" not in line for line in lines[:start])
    # The bar fills by samples: 8 of 12 after the first chunk (13 of 20 marks), not 1 of 2 chunks.
    assert any("[#############       ] chunk 1/2 (8/12 samples" in line for line in lines), err
    stored = rj.load_montecarlo(tmp_path / "mc" / "nominal.zarr")
    rc, out, err = run_cli(capsys, *common, "--samples", "20", "--out", str(tmp_path / "mc"))
    assert rc == 0, err
    d = strict_json(out)
    grown = d["designs"]["nominal"]
    assert "extending" in err and "from 12 samples" in err
    assert d["samples"] == grown["samples"] == 20 and grown["failed"] == 0
    # resumed_chunks: the number of chunks read back (chunk 0; chunk 1 was completed), as in Python.
    r = rj.load_montecarlo(tmp_path / "mc" / "nominal.zarr")
    assert grown["resumed_chunks"] == 1 and isinstance(r.resumed_chunks, int)
    assert_same(r, stored, 12)  # the stored samples kept, bitwise
    assert r.config["extended_from"][0]["samples"] == 12 and len(r.tracks) == len(stored.tracks)
    # Bitwise a fresh run of 20: the command's settings (4 tracks kept), its compiled programs.
    fresh = rj.run_montecarlo(rj.preset("cfd"), r.config["thrust"], 20, horizon=30.0, group=4, chunk=8, keep_tracks=4)
    assert_same(r, fresh)
    np.testing.assert_array_equal(r.tracks, fresh.tracks)
    assert grown["mean_final_position"] == fresh.summary()["mean_final_position"]
    assert first["resumed_chunks"] == 0
    # Another configuration, or fewer samples: one line, naming why; the store untouched.
    rc, out, err = run_cli(capsys, *common, "--samples", "28", "--seed", "1", "--out", str(tmp_path / "mc"))
    assert rc == 2 and err.count("remus-jax: error") == 1 and "another configuration (differs in: seed)" in err
    rc, out, err = run_cli(capsys, *common, "--samples", "8", "--out", str(tmp_path / "mc"))
    assert rc == 2 and err.count("remus-jax: error") == 1 and "holds a Monte Carlo run of 20 samples" in err
    assert rj.load_montecarlo(tmp_path / "mc" / "nominal.zarr").config["samples"] == 20


def _config(cfd, n):
    """The configuration of a run of `n` samples (built by a run of 4 that it then matches)."""
    r = rj.run_montecarlo(cfd, T, 4, **dict(KW, chunk=4))
    return dict(r.config, samples=n, group=2048, chunk=8192)


def test_opening_a_store_takes_no_longer_for_more_samples(cfd, tmp_path):
    # 10^8 samples, 12,208 chunks: the flags were read one chunk at a time (24 s to create,
    # 26 s to open again on this machine; 10^9 samples took four minutes). Now a new store
    # reads nothing and an existing one reads its flags in one file.
    config = _config(cfd, 100_000_000)
    # Counted, not timed (speed is the benchmarks'): the flags of all 12,208 chunks are one
    # stored chunk, read in one go, however many chunks the store has.
    st = MonteCarloStore.open(tmp_path / "big.zarr", config, requested=(2048, 8192))
    assert st.n_chunks == 12_208 and not st._done.any() and st.check() == {}
    again = MonteCarloStore.open(tmp_path / "big.zarr", config, requested=(2048, 8192))
    assert again.root["done"].nchunks == 1 and again.n_chunks == 12_208


def test_a_run_whose_results_would_not_fit_in_memory_is_refused_first(cfd, tmp_path, monkeypatch, capsys):
    from remus_jax import _misc

    monkeypatch.setattr(_misc, "available_memory", lambda: 16 * 2**30)

    def never(*a, **k):  # (without the check the run would go on to open the store and compute)
        raise AssertionError("the store was opened: nothing refused the run")

    monkeypatch.setattr(MonteCarloStore, "open", never)
    with pytest.raises(rj.ParameterError) as e:
        rj.run_montecarlo(cfd, T, 10**9, store=tmp_path / "huge.zarr", horizon=30.0)
    assert e.value.field == "samples" and "GiB of memory" in str(e.value) and "16.0 GiB is available" in str(e.value)
    assert not (tmp_path / "huge.zarr").exists()  # refused before the store was made
    rc, out, err = run_cli(capsys, "montecarlo", "--samples", "1000000000", "--out", str(tmp_path / "huge"))
    # 596 bytes a sample (31 profile positions, the scalars, the disturbance).
    assert_one_line_error(rc, err, "--samples: 1,000,000,000 samples' results (a MonteCarloResult holds them all) "
                                   "need about 555.1 GiB of memory, and 16.0 GiB is available")
    assert not (tmp_path / "huge" / "nominal.zarr").exists()


def test_progress_is_reported_before_the_first_chunk(cfd):
    seen = []

    def progress(*a):
        seen.append(a)

    real = _runner.sample_inputs

    def spy(*a, **k):  # the first chunk's inputs are drawn after the first report
        seen.append("chunk")
        return real(*a, **k)

    with pytest.MonkeyPatch.context() as m:
        m.setattr(_runner, "sample_inputs", spy)
        rj.run_montecarlo(cfd, T, 8, progress=progress, **dict(KW, chunk=4))
    assert seen == [(0, 2, 0), "chunk", (1, 2, 4), "chunk", (2, 2, 8)]
