"""Splitting a batch across the local devices (a 1-D mesh with `NamedSharding`).

On a CPU, JAX shows one device unless asked for more before it starts:
`jax.config.update("jax_num_cpu_devices", 2)`. Several CPU devices also need
`XLA_FLAGS=--xla_cpu_multi_thread_eigen=false` in the environment before JAX starts: without
it, sharded batches of while-loop programs (the design optimiser) were seen to hang here
(XLA's Eigen thread pool wedging, jaxlib 0.10.2, 2 cores), so [`shard_batch`][] then
falls back to one device with a warning. The `remus-jax` command sets both, with one
device per CPU core. Results do not depend on the number of devices: each batch item is
computed by the same program, wherever it runs.
"""

from __future__ import annotations

import os
import warnings

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

__all__ = ["batch_size", "shard_batch", "unpad", "cpu_sharding_is_safe"]

_EIGEN_FLAG = "--xla_cpu_multi_thread_eigen=false"


def cpu_sharding_is_safe() -> bool:
    """Whether XLA_FLAGS holds `--xla_cpu_multi_thread_eigen=false` (see the module docs)."""
    return _EIGEN_FLAG in os.environ.get("XLA_FLAGS", "")


def batch_size(tree) -> int:
    """The common leading-axis length of every leaf of `tree`."""
    sizes = {np.shape(x)[0] for x in jax.tree.leaves(tree)}
    if len(sizes) != 1:
        raise ValueError(f"leaves disagree on the batch size: {sorted(sizes)}")
    return sizes.pop()


def shard_batch(tree, devices=None):
    """Pad the leading axis of every leaf to a multiple of the device count (repeating the
    last item) and place the batch split across `devices` (default: all local devices).

    Returns `(sharded_tree, n)` with `n` the original batch size; see [`unpad`][].
    With one device the tree is returned as it is.
    """
    devices = jax.local_devices() if devices is None else list(devices)
    n = batch_size(tree)
    if len(devices) > 1 and all(d.platform == "cpu" for d in devices) and not cpu_sharding_is_safe():
        warnings.warn(
            f"{len(devices)} CPU devices but XLA_FLAGS lacks {_EIGEN_FLAG}: running on one device "
            "(sharded while loops can hang otherwise; see remus_jax.sharding)",
            RuntimeWarning,
            stacklevel=3,
        )
        devices = devices[:1]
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
    """The first `n` items of every leaf (undoes the padding of [`shard_batch`][])."""
    return jax.tree.map(lambda x: x[:n], tree)
