"""Ahead-of-time programs: a jitted program exported once (`jax.export`) and read back by
later processes, so that a warm `remus-jax` run skips tracing and lowering it in Python.

JAX's persistent compilation cache (`remus_jax._compilation_cache`) skips only XLA's
compile: to find a program in it, JAX must still trace the Python function and lower it
to StableHLO, which is most of a warm command's time. `call(name, fun, *args)` keeps the
exported StableHLO of `fun(*args)` in `<cache folder>/aot/` and, when it is there for the
same arguments, calls it without tracing `fun` (docs/usage.md, "Compilation and its
cache"). A first run exports, saves and calls the exported program too, so a cold and a
warm run execute one and the same program.

The file's name is a hash of everything the program depends on: `name`, the source of
every remus_jax module, the versions of JAX, jaxlib and the numerical libraries, the JAX
settings that change tracing, the backend, the arguments' tree structure with their
static (non-array) values, and the shapes and dtypes of their arrays. A file that does
not match (another version, edited code, other shapes), cannot be read or is damaged is
ignored and the program traced as without this module; so is a program that cannot be
exported (one with host callbacks). Off unless switched on (`enable(folder)`, done by
`enable_compilation_cache` when it sets up remus_jax's cache folder: `REMUS_JAX_CACHE_DIR=off`
switches both off).

The stored file is this module's own format (a JSON header and the serialized StableHLO),
not `Exported.serialize` (which needs the optional `flatbuffers` package): only programs
whose inputs and outputs are flat lists of arrays on one device, without effects, are
stored.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import sys
from pathlib import Path

__all__ = ["enable", "disable", "folder", "call"]

_FORMAT = 1
_MAGIC = b"remus_jax-aot\n"
_folder: Path | None = None
_stamp: str | None = None
#: The exported programs read or made in this process (jitted calls), by file name: a
#: program called twice is read once.
_loaded: dict = {}


def enable(path) -> None:
    """Keep exported programs in `path/aot` (created when the first is saved)."""
    global _folder
    _folder = Path(path) / "aot"


def disable() -> None:
    global _folder
    _folder = None
    _loaded.clear()


def folder() -> Path | None:
    """The folder of exported programs, or None when off."""
    return _folder


def _source_stamp() -> str:
    """A hash of remus_jax's sources and of the versions of the libraries a program is made of."""
    global _stamp
    if _stamp is None:
        import importlib.metadata as md

        h = hashlib.sha256()
        root = Path(__file__).resolve().parent
        for p in sorted(root.rglob("*.py")):
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
        for dist in ("jax", "jaxlib", "equinox", "optimistix", "lineax", "diffrax", "numpy"):
            try:
                h.update(f"{dist}={md.version(dist)}".encode())
            except md.PackageNotFoundError:
                h.update(f"{dist}=-".encode())
        h.update(sys.version.encode())
        _stamp = h.hexdigest()
    return _stamp


def _key(name, treedef, static, avals, out) -> str:
    import jax

    config = {k: str(getattr(jax.config, k, None)) for k in
              ("jax_enable_x64", "jax_default_matmul_precision", "jax_numpy_dtype_promotion",
               "jax_numpy_rank_promotion", "jax_default_prng_impl")}
    text = json.dumps([_FORMAT, name, _source_stamp(), config, jax.default_backend(), str(treedef),
                       [repr(s) for s in static], [_aval(a) for a in avals], str(out)])
    if re.search(r" at 0x[0-9a-fA-F]+", text):  # an object named by its address: no stable key
        raise ValueError("no stable key")
    return hashlib.sha256(text.encode()).hexdigest()[:40]


def _aval(a) -> list:
    return [list(a.shape), str(a.dtype), bool(a.weak_type)]


def _shaped(entry):
    import jax
    import numpy as np

    shape, dtype, weak = entry
    return jax.core.ShapedArray(tuple(shape), np.dtype(dtype), weak_type=bool(weak))


def _is_array(x) -> bool:
    import jax
    import numpy as np

    return isinstance(x, (jax.Array, np.ndarray, np.generic))


def call(name: str, fun, *args, out=None, quick: bool = True):
    """`fun(*args)` (an `eqx.filter_jit` function), through its exported program when
    enabled: read back from the folder, or exported, saved and called.

    Arrays among `args` (JAX or numpy, on one device) are the program's inputs; every
    other leaf (Python numbers, None, an equinox Module's static fields) is part of the
    program, as `fun`'s jit treats it. `fun` returns a tuple of arrays, or, with `out`
    (the `PyTreeDef` of what it returns, known to the caller without tracing), any pytree
    of arrays of that structure; a program whose output has another structure is not
    exported (it runs as it is). With `quick` (the default) the program is compiled with
    `CPU_COMPILER_OPTIONS` on the CPU; `quick=False` for a program that those options
    round differently (XLA's defaults, the bits of the program traced)."""
    if _folder is None:
        return fun(*args)
    import jax
    import numpy as np

    leaves, treedef = jax.tree.flatten(args, is_leaf=lambda x: x is None)
    if any(isinstance(x, jax.core.Tracer) for x in leaves):
        return fun(*args)  # called inside a traced function: part of that program
    dynamic = [i for i, x in enumerate(leaves) if _is_array(x)]
    if any(len(getattr(getattr(leaves[i], "sharding", None), "device_set", ())) > 1 for i in dynamic):
        return fun(*args)  # split across devices: an exported program is for one
    static = [x if i not in dynamic else None for i, x in enumerate(leaves)]
    # As they are (numpy arrays too): converting them here would be an eager program each.
    inputs = [leaves[i] for i in dynamic]
    avals = [jax.core.ShapedArray(np.shape(x), jax.dtypes.canonicalize_dtype(x.dtype),
                                  weak_type=bool(getattr(x, "weak_type", False))) for x in inputs]
    try:
        key = _key(name, treedef, static, avals, out)
    except Exception:  # a static value without a stable repr: no exported program
        return fun(*args)
    path = _folder / f"{name}-{key}.jaxprog"
    program = _loaded.get(path.name)
    if program is None:
        exported = _read(path)
        if exported is None:
            exported = _export(fun, leaves, treedef, dynamic, avals, out)
            if exported is None:
                return fun(*args)
            _write(path, exported)
        program = _named(exported, getattr(fun, "__name__", name), quick)
    try:
        results = tuple(program(*inputs))
    except Exception:  # a program read back that this process cannot run: trace it as usual
        _loaded.pop(path.name, None)
        return fun(*args)
    _loaded[path.name] = program
    return results if out is None else jax.tree.unflatten(out, results)


#: XLA's compile options for the exported programs on the CPU (`call(..., quick=True)`):
#: the commands' programs, which run for milliseconds and are compiled once per cache
#: folder, so XLA's compile time is what a user waits for. The CPU backend's older
#: (elemental) fusion emitters and LLVM's optimisation level 1 compile each of them in
#: 0.4-0.8 of the time of XLA's defaults (docs/performance.md, "Latency"). Codegen
#: options can change how a multiply and an add are fused, so the bits were compared, not
#: assumed: on the CPU measured every program exported with them gave the bits of the
#: program traced and compiled with XLA's defaults (on another CPU they agree to rounding:
#: tests/test_aot.py holds them to 1e-13), and one that did not (a manoeuvre's
#: history: its dense-output interpolation rounds differently in the last bit) is
#: exported with `quick=False`. JAX's persistent cache keys a compiled program by its
#: options too.
CPU_COMPILER_OPTIONS = {"xla_cpu_use_fusion_emitters": False, "xla_backend_optimization_level": 1}


def _named(exported, name: str, quick: bool = True):
    """The exported program's call, jitted under the function's own name (what
    `JAX_LOG_COMPILES` and the CLI's notice of a long compilation name), compiled with
    `CPU_COMPILER_OPTIONS` on the CPU where `quick`."""
    import jax

    def run(*arrays):
        return exported.call(*arrays)

    run.__name__ = run.__qualname__ = name
    quick = quick and tuple(exported.platforms) == ("cpu",) and jax.default_backend() == "cpu"
    return jax.jit(run, compiler_options=dict(CPU_COMPILER_OPTIONS) if quick else None)


def _export(fun, leaves, treedef, dynamic, avals, out):
    import jax

    def flat(*arrays):
        full = list(leaves)
        for i, x in zip(dynamic, arrays):
            full[i] = x
        result = fun(*jax.tree.unflatten(treedef, full))
        if out is None:
            if not isinstance(result, tuple):
                raise TypeError("an exported program returns a tuple of arrays")
            return result
        if jax.tree.structure(result) != out:
            raise TypeError("the program's output is not of the structure given")
        return tuple(jax.tree.leaves(result))

    flat.__name__ = flat.__qualname__ = getattr(fun, "__name__", "program")
    try:
        exported = jax.export.export(jax.jit(flat))(*avals)
    except Exception:  # host callbacks, or anything else export refuses: trace as usual
        return None
    if not _storable(exported):
        return None
    return exported


_FIELDS = frozenset({"fun_name", "in_tree", "in_avals", "out_tree", "out_avals", "_has_named_shardings",
                     "_in_named_shardings", "_out_named_shardings", "in_shardings_hlo", "out_shardings_hlo",
                     "nr_devices", "platforms", "ordered_effects", "unordered_effects", "disabled_safety_checks",
                     "mlir_module_serialized", "calling_convention_version", "module_kept_var_idx",
                     "uses_global_constants", "_get_vjp"})


def _storable(exp) -> bool:
    """Inputs and outputs flat lists of arrays, one device, no effects, no sharding: what
    `_write` stores and `_read` rebuilds exactly."""
    import jax

    if {f.name for f in dataclasses.fields(exp)} != _FIELDS:
        return False
    n_in, n_out = len(exp.in_avals), len(exp.out_avals)
    return (exp.in_tree == jax.tree.structure((tuple(range(n_in)), {}))
            and exp.out_tree == jax.tree.structure(tuple(range(n_out)))
            and exp.nr_devices == 1 and not exp.ordered_effects and not exp.unordered_effects
            and not exp.disabled_safety_checks
            and all(s is None for s in (*exp._in_named_shardings, *exp._out_named_shardings,
                                        *exp.in_shardings_hlo, *exp.out_shardings_hlo)))


def _write(path: Path, exp) -> None:
    header = {
        "format": _FORMAT,
        "fun_name": exp.fun_name,
        "in_avals": [_aval(a) for a in exp.in_avals],
        "out_avals": [_aval(a) for a in exp.out_avals],
        "has_named_shardings": bool(exp._has_named_shardings),
        "platforms": list(exp.platforms),
        "calling_convention_version": int(exp.calling_convention_version),
        "module_kept_var_idx": [int(i) for i in exp.module_kept_var_idx],
        "uses_global_constants": bool(exp.uses_global_constants),
        "module_sha256": hashlib.sha256(exp.mlir_module_serialized).hexdigest(),
    }
    data = _MAGIC + json.dumps(header).encode() + b"\n" + exp.mlir_module_serialized
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, path)  # whole or absent: a concurrent reader never sees half a file
    except OSError:  # a folder that cannot be written: the program still runs, unsaved
        pass


def _read(path: Path):
    """The exported program of `path`, or None when it is absent, damaged or not this format."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    try:
        import jax
        from jax import export

        if not data.startswith(_MAGIC):
            return None
        head, module = data[len(_MAGIC):].split(b"\n", 1)
        h = json.loads(head)
        if h["format"] != _FORMAT or hashlib.sha256(module).hexdigest() != h["module_sha256"]:
            return None
        in_avals = tuple(_shaped(a) for a in h["in_avals"])
        out_avals = tuple(_shaped(a) for a in h["out_avals"])
        return export.Exported(
            fun_name=h["fun_name"],
            in_tree=jax.tree.structure((tuple(range(len(in_avals))), {})),
            in_avals=in_avals,
            out_tree=jax.tree.structure(tuple(range(len(out_avals)))),
            out_avals=out_avals,
            _has_named_shardings=h["has_named_shardings"],
            _in_named_shardings=(None,) * len(in_avals),
            _out_named_shardings=(None,) * len(out_avals),
            in_shardings_hlo=(None,) * len(in_avals),
            out_shardings_hlo=(None,) * len(out_avals),
            nr_devices=1,
            platforms=tuple(h["platforms"]),
            ordered_effects=(),
            unordered_effects=(),
            disabled_safety_checks=(),
            mlir_module_serialized=module,
            calling_convention_version=h["calling_convention_version"],
            module_kept_var_idx=tuple(h["module_kept_var_idx"]),
            uses_global_constants=h["uses_global_constants"],
            _get_vjp=None,
        )
    except Exception:  # damaged, or written by another version: ignored, traced again
        return None
