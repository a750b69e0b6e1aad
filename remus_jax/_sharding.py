"""Splitting a batch across several devices (a 1-D mesh with `NamedSharding`).

Two ways, for two kinds of batch:

- `device_map(fn, devices)`: the batch is a stack of independent *items* (groups of
  Monte Carlo samples, chunks of a phase portrait); `jax.shard_map` gives each device
  its share of the items, and each device runs `fn` on them one after another
  (`lax.map`). Nothing is communicated between devices, and an item's result does not
  depend on the device count: the Monte Carlo runner gives bitwise the same numbers on
  one device and two, portraits the same to rounding (tested). This is what
  `remus_jax.run_montecarlo`, `remus_jax.phase_portrait` and the manoeuvre batches
  (`turning_test`, `zigzag_test`) use.
- `shard_batch(tree, devices)`: pad and place a vmapped batch across devices, letting
  XLA partition the vmapped program (opt-in for the design batch). **Caution on CPU:**
  sharded batches of the design optimiser (nested vmapped `lax.while_loop`s, whose loop
  condition then needs all devices) can hang in XLA with several CPU devices
  (docs/performance.md, "Phase portraits"). So it is never used by default.

On a CPU, JAX shows one device unless asked for more before it starts
(`jax.config.update("jax_num_cpu_devices", 2)`).
"""

from __future__ import annotations

import functools
import warnings

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ._misc import pad_to_multiple

__all__ = ["batch_size", "device_map", "put", "gather", "shard_batch", "unpad"]


@functools.lru_cache(maxsize=None)
def device_map(fn, devices: tuple):
    """`(jitted, mesh)`: `jitted(consts, batch)` applies `fn(consts, item)` to every item
    of `batch` (leading axis, a multiple of `len(devices)`), the items split across
    `devices` by `jax.shard_map` over a 1-D mesh, each device mapping its items one
    after another. `consts` is replicated. `fn` must be hashable and stable (a
    module-level function, or a partial made once), so the compiled program is reused."""
    mesh = Mesh(np.array(devices, dtype=object), ("batch",))

    def local(consts, batch):
        return jax.lax.map(lambda item: fn(consts, item), batch)

    # check_vma=False: the loops inside (diffrax) carry replicated constants and
    # per-device values together; nothing in them communicates between devices.
    sm = jax.shard_map(local, mesh=mesh, in_specs=(PartitionSpec(), PartitionSpec("batch")),
                       out_specs=PartitionSpec("batch"), check_vma=False)
    return jax.jit(sm), mesh


def put(tree, mesh, split: bool):
    """Place a pytree of host arrays on `mesh`: split along the leading axis, or replicated.
    Built from each process's own copy (`make_array_from_callback`), so it also works
    with several processes (`jax.distributed`)."""
    sharding = NamedSharding(mesh, PartitionSpec("batch") if split else PartitionSpec())

    def one(x):
        x = np.asarray(x)
        return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])

    return jax.tree.map(one, tree)


def gather(tree):
    """Every process's results as writable numpy arrays."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return jax.tree.map(np.array, multihost_utils.process_allgather(tree, tiled=True))
    return jax.tree.map(np.array, tree)


def batch_size(tree) -> int:
    """The common leading-axis length of every leaf of `tree`."""
    sizes = {np.shape(x)[0] for x in jax.tree.leaves(tree)}
    if len(sizes) != 1:
        raise ValueError(f"leaves disagree on the batch size: {sorted(sizes)}")
    return sizes.pop()


def shard_batch(tree, devices=None):
    """Pad the leading axis of every leaf to a multiple of the device count (repeating the
    last item) and place the batch split across `devices` (None: no sharding).

    Returns `(sharded_tree, n)` with `n` the original batch size; see `unpad`.
    With one device the tree is returned as it is.
    """
    n = batch_size(tree)
    if devices is None:
        return tree, n
    devices = list(devices)
    if len(devices) > 1 and all(d.platform == "cpu" for d in devices):
        warnings.warn(
            f"sharding across {len(devices)} CPU devices: sharded while-loop programs have been "
            "seen to hang on CPU (see remus_jax._sharding)",
            RuntimeWarning,
            stacklevel=3,
        )
    if len(devices) == 1:
        return tree, n
    k = len(devices)

    def prep(x):
        return pad_to_multiple(jnp.asarray(x), k)

    mesh = Mesh(np.array(devices), ("batch",))
    sharding = NamedSharding(mesh, PartitionSpec("batch"))
    return jax.device_put(jax.tree.map(prep, tree), sharding), n


def unpad(tree, n: int):
    """The first `n` items of every leaf (undoes the padding of `shard_batch`)."""
    return jax.tree.map(lambda x: x[:n], tree)
