"""The command line's compilation: JAX's persistent compilation cache on by default
(`REMUS_JAX_CACHE_DIR` moves it or switches it off), and a line on stderr while a program
compiles for long (remus_jax/cli/_compile.py)."""

import os
import subprocess
import sys
import time

from remus_jax import _compilation_cache
from remus_jax.cli import _compile


def test_the_cache_folder_is_the_users_cache_unless_moved_or_switched_off(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    if sys.platform not in ("darwin", "win32"):
        assert _compilation_cache.cache_dir({}) == tmp_path / "xdg" / "remus_jax" / "xla"
    assert _compilation_cache.cache_dir({"REMUS_JAX_CACHE_DIR": str(tmp_path / "here")}) == tmp_path / "here"
    for off in ("", "off", "OFF", "0", "none", "false", "no", " off "):
        assert _compilation_cache.cache_dir({"REMUS_JAX_CACHE_DIR": off}) is None, off


def _env(**extra):
    # The suite's own shared cache (tests/conftest.py) would take precedence: a user has none.
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAX_PERSISTENT"))}
    return {**env, **extra}


def _counted(**extra):
    # Counting what a command lowers needs no empty cache: JAX logs every program it lowers
    # (compiled, or read back from its persistent cache) once. So the counting runs share the
    # suite's XLA cache (tests/conftest.py; remus_jax then keeps it, without its own folder or
    # exported programs, remus_jax/_compilation_cache.py), and compile only what no other test
    # has compiled yet.
    return {**os.environ, "REMUS_JAX_CACHE_DIR": "off", "JAX_LOG_COMPILES": "1", **extra}


def _analyse(env):
    return subprocess.run([sys.executable, "-m", "remus_jax", "analyse", "--preset", "cfd"], env=env,
                          capture_output=True, text=True, timeout=600)


def test_a_command_fills_the_cache_and_a_second_run_reads_it_back(tmp_path):
    cache = tmp_path / "xla"
    first = _analyse(_env(REMUS_JAX_CACHE_DIR=str(cache)))
    assert first.returncode == 0, first.stderr
    entries = sorted(p.name for p in cache.iterdir())
    assert entries, "nothing cached"
    # The second run compiles nothing new (every program read back): the folder is unchanged,
    # and the answer is the same.
    second = _analyse(_env(REMUS_JAX_CACHE_DIR=str(cache)))
    assert second.returncode == 0 and second.stdout == first.stdout
    assert sorted(p.name for p in cache.iterdir()) == entries


def test_the_cache_switched_off_or_unwritable_leaves_the_command_working(tmp_path):
    off = _analyse(_env(REMUS_JAX_CACHE_DIR="off", HOME=str(tmp_path / "home"), XDG_CACHE_HOME=str(tmp_path / "x")))
    assert off.returncode == 0
    assert not (tmp_path / "x").exists()  # nothing written anywhere
    blocked = tmp_path / "file"
    blocked.write_text("")
    p = _analyse(_env(REMUS_JAX_CACHE_DIR=str(blocked / "sub")))
    assert p.returncode == 0 and p.stdout == off.stdout
    lines = [line for line in p.stderr.splitlines() if "compilation cache off" in line]
    assert len(lines) == 1 and "REMUS_JAX_CACHE_DIR" in lines[0], p.stderr


def test_a_long_compilation_is_announced_once_and_a_short_one_not():
    said = []
    notice = _compile.CompileNotice(said.append, after=0.2)
    event = "/jax/core/compile/backend_compile_duration"
    notice.start(event, 0.0, fun_name="jit(quick)")
    notice.finish(event, 0.01, fun_name="jit(quick)")
    notice.start(event, 0.0, fun_name="jit(slow)")
    time.sleep(0.6)
    notice.finish(event, 0.6, fun_name="jit(slow)")
    notice.start(event, 0.0, fun_name="jit(slow)")  # the same program again: said already
    time.sleep(0.4)
    notice.finish(event, 0.4, fun_name="jit(slow)")
    notice.start("/jax/some/other/event", 0.0, fun_name="jit(other)")  # not a compilation
    assert len(said) == 1 and said[0].startswith("compiling jit(slow)"), said
    assert notice.count == 3


def test_the_library_keeps_a_cache_folder_jax_has_already():
    import jax

    import remus_jax as rj

    before = jax.config.jax_compilation_cache_dir  # the suite's own (tests/conftest.py)
    assert before
    assert rj.enable_compilation_cache("/nonexistent/elsewhere") == before
    assert jax.config.jax_compilation_cache_dir == before


def test_analyse_traces_and_compiles_a_few_programs_not_one_per_operation():
    # Counted, not timed: every program JAX lowers (compiled, or read back from a cache)
    # is logged once with JAX_LOG_COMPILES. Eager operations on concrete values (each an
    # XLA program of its own) are done in numpy; the analysis is a few programs: the
    # model, Eq. 14-15 at x0, the equilibrium search (and what optimistix's Newton
    # traces inside it).
    p = subprocess.run([sys.executable, "-m", "remus_jax", "analyse", "--preset", "cfd"], capture_output=True,
                       text=True, timeout=600, env=_counted())
    assert p.returncode == 0, p.stderr
    compiled = [line.split("Compiling ", 1)[1].split()[0] for line in p.stderr.splitlines() if "Compiling " in line]
    assert "jit(_solve_starts)" in compiled
    assert len(compiled) <= 7, compiled


def test_manoeuvre_traces_and_compiles_a_few_programs_not_one_per_operation():
    # As for analyse: every program lowered is logged once. The manoeuvre command is the
    # model; one short rudder program (the turning circles, both zig-zags and the
    # pull-out share it: the same shapes); the Newton polish of its steady states (and
    # what optimistix's Newton traces inside it); the spiral curve's continuation march
    # and its equilibria at the bounds (with the few conversions of remus_jax._spiral and
    # remus_jax._continuation); the Nomoto terms; one re-integration of a run's pieces
    # (the IMO table's history and the zig-zag fit's quadrature share it) and the fit.
    # The lanes' arguments are assembled in numpy: no XLA program per operation.
    p = subprocess.run([sys.executable, "-m", "remus_jax", "manoeuvre", "--preset", "cfd", "--json"],
                       capture_output=True, text=True, timeout=900,
                       env=_counted())
    assert p.returncode == 0, p.stderr
    compiled = [line.split("Compiling ", 1)[1].split()[0] for line in p.stderr.splitlines() if "Compiling " in line]
    for name in ("jit(_program_jit)", "jit(_polish_program)", "jit(_pieces_history)", "jit(_fit_program)"):
        assert compiled.count(name) == 1, (name, compiled)
    assert len(compiled) <= 18, compiled


def test_design_traces_and_compiles_a_few_programs_not_one_per_operation():
    # Counted, not timed (JAX_LOG_COMPILES logs every program lowered once): the design
    # command's set-up is numpy, its design one KKT Newton program (the problem of one
    # taken from its padded batch on the host), both critical scales one program (grid,
    # bracket and bisection), and the rest optimistix's few eager enum operations while
    # the KKT program traces. No model is compiled for a thrust the design does not use.
    p = subprocess.run([sys.executable, "-m", "remus_jax", "design", "--preset", "cfd", "--margin", "0.05", "--json"],
                       capture_output=True, text=True, timeout=900,
                       env=_counted())
    assert p.returncode == 0, p.stderr
    compiled = [line.split("Compiling ", 1)[1].split()[0] for line in p.stderr.splitlines() if "Compiling " in line]
    assert compiled.count("jit(_design_kkt_batch)") == 1 and compiled.count("jit(_critical)") == 1, compiled
    assert "jit(_compile)" not in compiled, compiled
    assert len(compiled) <= 6, compiled


def test_a_warm_analyse_calls_its_exported_programs_without_tracing_them(tmp_path):
    # Counted, not timed: with the cache folder reused, the equilibrium search and x0's
    # verdict are read back from its aot/ folder (remus_jax/_aot.py) and called under
    # their own names; only the model is traced, so none of the eager operations that
    # optimistix's Newton lowers while it traces is left. JAX_LOG_COMPILES logs every
    # program lowered, read back or not.
    env = _env(REMUS_JAX_CACHE_DIR=str(tmp_path / "xla"), JAX_LOG_COMPILES="1")
    first = _analyse(env)
    assert first.returncode == 0, first.stderr
    assert sorted(p.name.split("-")[0] for p in (tmp_path / "xla" / "aot").iterdir()) == ["solve_starts", "x0_verdict"]
    cold = [line.split("Compiling ", 1)[1].split()[0] for line in first.stderr.splitlines() if "Compiling " in line]
    assert "jit(convert_element_type)" in cold, cold  # traced once, to be exported
    second = _analyse(env)
    assert second.returncode == 0 and second.stdout == first.stdout
    compiled = [line.split("Compiling ", 1)[1].split()[0] for line in second.stderr.splitlines() if "Compiling " in line]
    assert sorted(compiled) == ["jit(_compile)", "jit(_solve_starts)", "jit(_x0_verdict)"], compiled
