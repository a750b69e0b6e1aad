"""Splitting a batch across several devices (a 1-D mesh with `NamedSharding`).

Opt-in: pass `devices` explicitly. On a CPU, JAX shows one device unless asked for more
before it starts (`jax.config.update("jax_num_cpu_devices", 2)`). **Caution on CPU:** with
two CPU devices on this project's 2-core machine (jaxlib 0.10.2), sharded batches of the
design optimiser (nested `lax.while_loop`s) were seen to hang in XLA, with or without
`XLA_FLAGS=--xla_cpu_multi_thread_eigen=false`; when they ran, a batch of 10^4 designs
took 0.62-0.67 s on two devices against 1.0-1.2 s on one. So nothing in the package
shards by default, and the tests do not run sharded. Results do not depend on the number
of devices beyond rounding (XLA vectorises different batch sizes differently).
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

__all__ = ["batch_size", "shard_batch", "unpad"]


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
            "seen to hang on CPU (see remus_jax.sharding)",
            RuntimeWarning,
            stacklevel=3,
        )
    if len(devices) == 1:
        return tree, n
    k = len(devices)
    pad = (-n) % k

    def prep(x):
        x = jnp.asarray(x)
        if pad:
            x = jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)], axis=0)
        return x

    mesh = Mesh(np.array(devices), ("batch",))
    sharding = NamedSharding(mesh, PartitionSpec("batch"))
    return jax.device_put(jax.tree.map(prep, tree), sharding), n


def unpad(tree, n: int):
    """The first `n` items of every leaf (undoes the padding of `shard_batch`)."""
    return jax.tree.map(lambda x: x[:n], tree)
