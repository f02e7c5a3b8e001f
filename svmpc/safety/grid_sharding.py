"""The device mesh of a sharded grid solve: the leading grid axis partitioned over N devices.

The fused scheme (:mod:`svmpc.safety.fused_scheme`) runs unchanged on arrays
laid out by a :class:`GridSharding`: a one-axis ``jax.sharding.Mesh`` over the
devices, ``NamedSharding(mesh, PartitionSpec("grid", None, ...))`` on every
node array, and ``jit`` lets XLA's SPMD partitioner insert the collectives the
stencils need (the halo rows of the leading axis, the max of the residual and
of the CFL bound).  No message passing of our own.

The leading axis must be divisible by the device count: jax refuses uneven
shardings of an array (``IndivisibleError``), and padding the axis would move
its boundary rule off the grid's edge.  One device is not a mesh at all:
:func:`grid_sharding` returns None and the solve takes the unsharded path.

Several hosts: every process calls :func:`start_distributed` (a wrapper of
``jax.distributed.initialize``) before anything touches a device; the mesh then
spans every process's devices, each process holds its own rows, and
:meth:`GridSharding.gather` hands every process the whole value.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from svmpc.errors import ConfigError

MESH_AXIS = "grid"
HOST_DEVICE_FLAG = "--xla_force_host_platform_device_count"
CPU_COLLECTIVES = "gloo"  # jax's CPU collectives between processes (jax_cpu_collectives_implementation)


def backends_started() -> bool:
    """Whether JAX has already started its backends (then XLA_FLAGS is no longer read)."""
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):  # pragma: no cover - another jax: assume the worst
        return True


def request_host_devices(local_devices: int) -> bool:
    """Ask XLA for ``local_devices`` CPU devices in this process (XLA_FLAGS), before JAX starts.

    Returns whether the request was made: not when JAX has started already, nor when
    XLA_FLAGS already names a host device count (the user's own setting wins).  The flag
    only affects the CPU platform: a GPU host keeps its GPUs.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if local_devices <= 1 or HOST_DEVICE_FLAG in flags or backends_started():
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {HOST_DEVICE_FLAG}={local_devices}".strip()
    return True


def start_distributed(coordinator: str, processes: int, process_id: int) -> None:
    """``jax.distributed.initialize`` for one process of a multi-host solve (CPU collectives: gloo)."""
    import jax

    if not (isinstance(processes, int) and processes >= 2 and 0 <= process_id < processes):
        raise ConfigError(f"--num-processes must be >= 2 and --process-id in [0, {processes - 1}], got "
                          f"{processes} and {process_id}")
    host, _, port = coordinator.rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(f"--coordinator: expected HOST:PORT, got {coordinator!r}")
    jax.config.update("jax_cpu_collectives_implementation", CPU_COLLECTIVES)
    try:
        jax.distributed.initialize(coordinator, num_processes=processes, process_id=process_id)
    except (RuntimeError, ValueError) as exc:  # jaxlib's XlaRuntimeError is a RuntimeError
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f"jax.distributed.initialize({coordinator}, {processes} processes, id {process_id}) "
                          f"failed: {first}") from None


@dataclass(frozen=True)
class GridSharding:
    """A one-axis mesh over ``devices`` and the leading-axis partition of node arrays."""

    mesh: "object"  # jax.sharding.Mesh (typed loosely: importing this module does not start jax)

    @property
    def devices(self) -> int:
        return int(self.mesh.devices.size)

    def spec(self, ndim: int):
        """``NamedSharding`` of an ``ndim``-dimensional node array: axis 0 over the mesh, the rest whole."""
        from jax.sharding import NamedSharding, PartitionSpec

        return NamedSharding(self.mesh, PartitionSpec(MESH_AXIS, *([None] * (ndim - 1))))

    def put(self, host: np.ndarray):
        """A global array of ``host`` (the same in every process), each device given its own rows."""
        host = np.asarray(host)
        return self.put_rows(host.shape, host.dtype, lambda rows: host[rows])

    def put_rows(self, shape: Sequence[int], dtype, rows_of: Callable[[slice], np.ndarray]):
        """A global array of ``shape`` whose rows ``rows_of(slice)`` each device builds on its own (no full copy)."""
        import jax

        def shard(index):
            return np.asarray(rows_of(index[0]), dtype=dtype)

        return jax.make_array_from_callback(tuple(shape), self.spec(len(shape)), shard)

    def constrain(self, values):
        """``values`` kept on the mesh inside a jitted step."""
        import jax

        return jax.lax.with_sharding_constraint(values, self.spec(values.ndim))

    def gather(self, values) -> np.ndarray:
        """The whole array in this process (across hosts: an all-gather)."""
        import jax

        if jax.process_count() > 1:
            from jax.experimental import multihost_utils

            return np.asarray(multihost_utils.process_allgather(values, tiled=True))
        return np.asarray(values)


def check_devices_divide(shape: Sequence[int], devices: int, where: str, axis_name: str = "axis 0") -> None:
    """Refuse a leading axis that ``devices`` do not divide, naming the nearest sizes that they do."""
    first = int(shape[0])
    if devices > first:
        raise ConfigError(f"{where}: {devices} devices for a leading axis ({axis_name}) of {first} nodes: "
                          f"each device needs at least one node of it")
    if first % devices:
        below, above = first - first % devices, first + devices - first % devices
        raise ConfigError(f"{where}: {devices} devices do not divide the leading grid axis ({axis_name}, {first} "
                          f"nodes); the axis is partitioned evenly: give it {below} or {above} nodes")


def grid_sharding(devices: int, shape: Sequence[int], where: str = "--devices",
                  axis_name: str = "axis 0") -> GridSharding | None:
    """The mesh of a solve on ``devices`` devices, or None for one device (the unsharded path).

    ConfigError (one line) when JAX sees fewer devices, or when they do not divide the leading axis.
    """
    if devices == 1:
        return None
    import jax
    from jax.sharding import Mesh

    check_devices_divide(shape, devices, where, axis_name)
    available = jax.devices()
    if devices > len(available):
        platform = available[0].platform
        hint = (f"on a CPU start with XLA_FLAGS={HOST_DEVICE_FLAG}={devices} (svmpc value sets it unless "
                f"XLA_FLAGS already names a count)"
                if platform == "cpu" else f"this host has {len(available)}")
        raise ConfigError(f"{where} {devices}: JAX sees {len(available)} {platform} device(s); {hint}")
    if jax.process_count() > 1 and devices != len(available):
        raise ConfigError(f"{where} {devices}: a multi-process solve runs on every process's devices "
                          f"({len(available)} in all)")
    return GridSharding(Mesh(np.array(available[:devices]), (MESH_AXIS,)))



def memory_pool(sharding: GridSharding) -> tuple[int | None, int, str]:
    """(bytes of one memory pool, how many of the mesh's devices share it, its name) for the memory check.

    A GPU reports its own limit (``memory_stats()['bytes_limit']``) and is a pool of its own; CPU
    devices report none and share this host's RAM (None: :func:`svmpc.config.limits.available_memory_bytes`).
    """
    import jax

    first = sharding.mesh.devices.flat[0]
    try:
        stats = first.memory_stats()
    except (RuntimeError, NotImplementedError, AttributeError):
        stats = None
    if stats and stats.get("bytes_limit"):
        return int(stats["bytes_limit"]), 1, f"of {first.platform} memory a device has"
    here = jax.process_index()
    local = sum(1 for device in sharding.mesh.devices.flat if device.process_index == here)
    return None, max(local, 1), "available on this host"
