"""Ctrl-C ends `remus-jax` with exit status 130 and one line, `remus-jax: interrupted`.

Interrupted while XLA compiled a program in its own threads, `remus-jax design` and
`remus-jax manoeuvre` used to print that line and then die of a segmentation fault: the
interpreter's shutdown freed JAX's client under the compiling thread. `remus_jax.cli.main`,
run as the program, now ends the process at once with status 130 after the interrupt has
been reported. These tests start the real command in a fresh process and send SIGINT while
its main thread waits and another thread works (a compilation or a run in flight, read
from /proc: Linux only), the moment that crashed it: with `main(sys.argv[1:])`, which
returns 130 and lets the interpreter shut down as before the fix, each of the two tests
failed 3 times out of 3 (exit status -11).
"""

import os
import signal
import subprocess
import sys
import time

import pytest

from remus_jax.cli import main

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads thread states from /proc")

# The console script's `sys.exit(main())`. Ctrl-C reaches a program run from a shell with
# Python's handler of SIGINT installed, which a child of a process that ignores SIGINT (as
# a pytest-xdist worker may) would not get: installed here.
COMMAND = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
           "from remus_jax.cli import main; sys.exit(main())")


def _thread_states(pid):
    """{thread id: state letter} of process `pid` (R running, S sleeping, ...)."""
    states = {}
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{tid}/stat") as f:
                stat = f.read()
            states[int(tid)] = stat[stat.rindex(")") + 2]
    except OSError:  # the process (or a thread) has ended
        pass
    return states


def _interrupt_while_xla_works(argv, timeout=120.0):
    """Run `remus-jax ARGV` in a fresh process (as the console script does, `main()` with
    no arguments), send SIGINT once its main thread has waited for 0.1 s while another
    thread runs (XLA compiling or running, after JAX has started its thread pools), and
    return (exit status, stderr)."""
    # A real compilation: neither the test session's cache of compiled programs nor the
    # one remus-jax keeps for its user (REMUS_JAX_CACHE_DIR=off).
    env = dict(os.environ, REMUS_JAX_CACHE_DIR="off")
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    streak = [0]

    def ready(pid):
        states = _thread_states(pid)
        waiting = states.get(pid) == "S" and any(s == "R" for t, s in states.items() if t != pid)
        streak[0] = streak[0] + 1 if waiting and len(states) > 8 else 0
        return streak[0] >= 5

    return _interrupt_when(argv, env, ready, timeout, poll=0.02)


def _interrupt_when(argv, env, ready, timeout, poll):
    """`remus-jax ARGV` in a fresh process, SIGINT sent once `ready(pid)` holds (checked
    every `poll` s, for at most `timeout` s); returns (exit status, stderr)."""
    p = subprocess.Popen([sys.executable, "-c", COMMAND, *argv], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True, env=env)
    try:
        start = time.monotonic()
        while p.poll() is None and time.monotonic() - start < timeout:
            if ready(p.pid):
                break
            time.sleep(poll)
        assert p.poll() is None, "the command ended before it could be interrupted"
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    return p.returncode, err


@pytest.mark.parametrize("argv", [["design", "--preset", "cfd", "--margin", "0.05"],
                                  ["manoeuvre", "--preset", "cfd"]], ids=["design", "manoeuvre"])
def test_ctrl_c_while_xla_compiles_exits_130_with_one_line(argv):
    rc, err = _interrupt_while_xla_works(argv)
    assert rc == 130, f"exit status {rc} (-11: a segmentation fault)\n{err}"
    assert err.rstrip("\n").splitlines()[-1] == "remus-jax: interrupted", err
    assert "Traceback" not in err and "Fatal Python error" not in err, err


def test_ctrl_c_while_jax_is_imported_exits_130_with_one_line():
    # Interrupted in the middle of their import, numpy and jaxlib raised an ImportError with a
    # traceback (or lost the interrupt, or crashed); `main` now holds Ctrl-C back until JAX
    # is imported. The moment: numpy's extension mapped into the process, JAX not yet.
    env = dict(os.environ, REMUS_JAX_CACHE_DIR="off")
    def ready(pid):
        try:
            with open(f"/proc/{pid}/maps") as f:
                return "_multiarray_umath" in f.read()
        except OSError:
            return False

    rc, err = _interrupt_when(["analyse", "--preset", "cfd"], env, ready, 60.0, poll=0.005)
    assert rc == 130 and err == "remus-jax: interrupted\n", (rc, err)


def test_a_ctrl_c_inside_a_gc_callback_is_not_lost():
    # JAX runs a Python callback at every garbage collection; a KeyboardInterrupt raised in
    # one is printed as ignored, and the command went on. The program's handler delivers it
    # again just after, outside the callback.
    import gc
    import threading

    from remus_jax import cli

    calls = []

    def slow_callback(phase, info):  # the first collection's callback takes 0.3 s: the signal lands in it
        if phase == "start" and not calls:
            calls.append(time.monotonic())
            while time.monotonic() - calls[0] < 0.3:
                pass

    previous = signal.signal(signal.SIGINT, cli._interrupt)
    gc.callbacks.append(slow_callback)
    try:
        threading.Timer(0.1, os.kill, (os.getpid(), signal.SIGINT)).start()
        with pytest.raises(KeyboardInterrupt):
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline:
                gc.collect(0)
    finally:
        gc.callbacks.remove(slow_callback)
        signal.signal(signal.SIGINT, previous)
    assert calls, "the callback never ran"


def test_main_called_in_process_returns_130_and_does_not_end_the_process(capsys, monkeypatch):
    from remus_jax.cli import analyse

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(analyse, "run", interrupted)
    assert main(["analyse", "--preset", "cfd"]) == 130  # this process goes on
    assert capsys.readouterr().err == "remus-jax: interrupted\n"
