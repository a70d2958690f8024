"""Several processes, one batch: `jax.distributed` for the CLI's jobs.

Every process runs the same command with the same arguments; `jax.devices()` then lists
every process's devices, the driver splits each batch over all of them (`shard_map`,
CPU collectives over Gloo) and every process gets the whole result back. Process 0
writes the results folder; the others write nothing.
"""

import jax


def check(coordinator: str | None, processes: int | None, process_id: int | None) -> bool:
    """Whether the three settings ask for several processes; ValueError when they are
    incomplete or inconsistent."""
    given = [v is not None for v in (coordinator, processes, process_id)]
    if not any(given):
        return False
    if not all(given):
        raise ValueError("--coordinator HOST:PORT, --processes N and --process-id I go together")
    assert coordinator is not None and processes is not None and process_id is not None
    host, _, port = coordinator.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--coordinator must be HOST:PORT, got {coordinator!r}")
    if processes < 1:
        raise ValueError(f"--processes must be ≥ 1, got {processes}")
    if not 0 <= process_id < processes:
        raise ValueError(f"--process-id must be in 0…{processes - 1}, got {process_id}")
    return True


def start(coordinator: str, processes: int, process_id: int, timeout_s: int = 300) -> None:
    """Join the run (`jax.distributed.initialize`) before any JAX computation. An error
    JAX raises is a RuntimeError naming the process and the coordinator; a coordinator
    that does not answer within ``timeout_s`` ends the process (JAX aborts it, with
    "DEADLINE_EXCEEDED" on stderr)."""
    try:
        jax.distributed.initialize(
            coordinator,
            num_processes=processes,
            process_id=process_id,
            initialization_timeout=timeout_s,
        )
    except Exception as exc:  # jaxlib's errors are not one type
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RuntimeError(
            f"process {process_id} of {processes} could not join the run at {coordinator}: {text}"
        ) from None
