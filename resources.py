"""What a run, a sweep or a replay needs of the machine, estimated before it starts.

A run that cannot fit should be refused in one line at the start, not die with a
``MemoryError`` minutes later. The estimates are upper bounds of the working set
(the step's temporaries and the recorded trajectory), calibrated by
``benchmarks/bench_memory.py`` and ``/usr/bin/time -f %M`` of short runs:

- dense neighbourhoods hold a few (n, n) float64 matrices per run (distances,
  offsets (n, n, 2), masks): about 6 n^2 doubles;
- sparse neighbourhoods (k-d tree pairs) hold 2.7-2.9 KiB per robot per step
  (50,000 to 200,000 robots of a ``--scaled`` run), counted as 4 KiB;
- a recorded trajectory holds positions and velocities, 32 bytes per robot per
  recorded step, twice at the end of a run (the per-step arrays and the stacked
  arrays of the result);
- flocking metrics (``--save-metrics``) compute ``pdist`` of all robots at each
  recorded step: about 32 bytes per pair of robots (8,000 robots: 1 GiB).
"""

from __future__ import annotations

import os
import sys

from parameters import Config, ConfigError

DENSE_DOUBLES_PER_PAIR = 6          # (n, n) float64 arrays alive at once in a dense step
SPARSE_BYTES_PER_ROBOT = 4096       # k-d tree pairs, offsets and masks per robot
RECORD_BYTES_PER_ROBOT_STEP = 64    # positions and velocities, float64 (x, y) each, twice
METRICS_BYTES_PER_PAIR = 32         # pdist and its temporaries, per pair of robots
BASE_BYTES = 64 * 2**20             # interpreter, numpy, scipy, matplotlib


def available_memory() -> int:
    """Bytes this process may still take: ``MemAvailable`` of /proc/meminfo on
    Linux, else physical memory from ``sysconf``; a large number if neither is known."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 2**62


def run_bytes(n_robots: int, sparse: bool, batch: int = 1, recorded_steps: int = 0,
              metrics: bool = False) -> int:
    """Estimated peak bytes of ``batch`` runs of ``n_robots`` stepped together,
    recording ``recorded_steps`` states each (and flocking metrics if ``metrics``)."""
    n = int(n_robots)
    per_run = SPARSE_BYTES_PER_ROBOT * n if sparse else DENSE_DOUBLES_PER_PAIR * 8 * n * n
    per_run += RECORD_BYTES_PER_ROBOT_STEP * n * max(0, int(recorded_steps))
    if metrics:
        per_run += METRICS_BYTES_PER_PAIR * n * (n - 1) // 2
    return BASE_BYTES + int(batch) * per_run


def gib(b: float) -> str:
    """Bytes as GiB for messages: ``'1.5 GiB'``."""
    return f"{b / 2**30:.1f} GiB"


def check_fits(need: int, what: str, hint: str = "", available: int | None = None) -> None:
    """Raise ConfigError naming ``what`` if ``need`` bytes exceed what is available."""
    have = available_memory() if available is None else available
    if need > have:
        extra = f"; {hint}" if hint else ""
        raise ConfigError(f"{what}: needs about {gib(need)} of memory, "
                          f"this machine has {gib(have)} available{extra}")


def check_run_fits(cfg: Config, sparse: bool, batch: int = 1, recorded_steps: int = 0,
                   available: int | None = None, metrics: bool = False) -> None:
    """Refuse a run (or a batch of runs) of ``cfg`` that cannot fit in memory; the
    message says how many robots would fit."""
    def need(n):
        return run_bytes(n, sparse, batch, recorded_steps, metrics)

    have = available_memory() if available is None else available
    if need(cfg.robots) <= have:
        return
    # The largest population that fits (need grows with n), to two significant digits.
    low, high = 0, int(cfg.robots)
    while high - low > 1:
        mid = (low + high) // 2
        low, high = (mid, high) if need(mid) <= have else (low, mid)
    step = 10 ** max(0, len(str(low)) - 2)
    fits = low // step * step
    what = f"robots={cfg.robots}" + (f" x {batch} runs" if batch > 1 else "")
    check_fits(need(cfg.robots), what, f"about {fits} robots fit" if fits else
               "not even one robot fits", have)


# --------------------------------------------------------------------------------------
# The memory allocator (opt-in)
# --------------------------------------------------------------------------------------
ALLOCATOR_ENV = "FLOCKING_MALLOC"       # "tuned": the command lines call tune_allocator()
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3     # glibc malloc.h
_TUNED: list = []


def tune_allocator() -> bool:
    """Let glibc keep freed memory for reuse instead of handing it back to the kernel;
    returns whether the allocator is tuned (a no-op off glibc).

    glibc serves arrays above 128 KiB with ``mmap`` and returns them on free, so in a
    big swarm every fresh numpy temporary costs page faults again at every step. This
    raises the mmap threshold to 32 MiB and keeps up to 256 MiB of freed heap: speed
    and resident memory change, never a result. Not called on import: the command
    lines call it with ``FLOCKING_MALLOC=tuned``, the big-swarm benchmarks always.
    """
    if _TUNED:
        return _TUNED[0]
    tuned = False
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            libc = ctypes.CDLL("libc.so.6")
            tuned = all(libc.mallopt(option, value) == 1 for option, value in (
                (_M_MMAP_THRESHOLD, 32 * 2**20), (_M_TRIM_THRESHOLD, 256 * 2**20),
                (_M_TOP_PAD, 64 * 2**20)))
        except (OSError, AttributeError):          # not glibc (musl): leave it
            tuned = False
    _TUNED.append(tuned)
    return tuned


def tune_allocator_if_asked() -> bool:
    """:func:`tune_allocator` when ``FLOCKING_MALLOC=tuned``; whether it tuned."""
    return os.environ.get(ALLOCATOR_ENV, "") == "tuned" and tune_allocator()


def allocator_tuned() -> bool:
    """Whether this process has tuned the allocator."""
    return bool(_TUNED and _TUNED[0])
