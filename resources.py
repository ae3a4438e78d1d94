"""What a run or a sweep needs of the machine, estimated before it starts.

A run that cannot fit should be refused in one line at the start, not die with a
``MemoryError`` minutes later. The estimates are upper bounds of the working set
(the step's temporaries and the recorded trajectory), calibrated by
``benchmarks/bench_memory.py``:

- dense neighbourhoods hold a few (n, n) float64 matrices per run (distances,
  offsets (n, n, 2), masks): about 6 n^2 doubles;
- sparse neighbourhoods (k-d tree pairs) hold about 2 KiB per robot per step;
- a recorded trajectory holds positions and velocities, 32 bytes per robot per
  recorded step.
"""

from __future__ import annotations

import os

from config import Config, ConfigError

DENSE_DOUBLES_PER_PAIR = 6          # (n, n) float64 arrays alive at once in a dense step
SPARSE_BYTES_PER_ROBOT = 2048       # k-d tree pairs, offsets and masks per robot
RECORD_BYTES_PER_ROBOT_STEP = 32    # positions and velocities, float64 (x, y) each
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


def run_bytes(n_robots: int, sparse: bool, batch: int = 1, recorded_steps: int = 0) -> int:
    """Estimated peak bytes of ``batch`` runs of ``n_robots`` stepped together,
    recording ``recorded_steps`` states each."""
    n = int(n_robots)
    per_run = SPARSE_BYTES_PER_ROBOT * n if sparse else DENSE_DOUBLES_PER_PAIR * 8 * n * n
    per_run += RECORD_BYTES_PER_ROBOT_STEP * n * max(0, int(recorded_steps))
    return BASE_BYTES + int(batch) * per_run


def _gib(b: float) -> str:
    return f"{b / 2**30:.1f} GiB"


def check_fits(need: int, what: str, hint: str = "", available: int | None = None) -> None:
    """Raise ConfigError naming ``what`` if ``need`` bytes exceed what is available."""
    have = available_memory() if available is None else available
    if need > have:
        extra = f"; {hint}" if hint else ""
        raise ConfigError(f"{what}: needs about {_gib(need)} of memory, "
                          f"this machine has {_gib(have)} available{extra}")


def check_run_fits(cfg: Config, sparse: bool, batch: int = 1, recorded_steps: int = 0,
                   available: int | None = None) -> None:
    """Refuse a run (or a batch of runs) of ``cfg`` that cannot fit in memory."""
    need = run_bytes(cfg.robots, sparse, batch, recorded_steps)
    have = available_memory() if available is None else available
    if need <= have:
        return
    # The largest population that would fit, for the message.
    n = int(cfg.robots)
    while n > 1 and run_bytes(n, sparse, batch, recorded_steps) > have:
        n //= 2
    what = f"robots={cfg.robots}" + (f" x {batch} runs" if batch > 1 else "")
    check_fits(need, what, f"about {n} robots fit", have)
