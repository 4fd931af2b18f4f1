"""Resource estimates: refuse work that cannot fit the machine before anything starts.

A sweep of ten million seeds or a trial of ``1e7`` s does not fail gracefully once it is
running: it grows until the machine swaps or the disk fills. :func:`check_sweep` estimates
what a sweep needs and raises :class:`~lim.core.base.errors.BadInput` with the estimate when it
exceeds what the machine has.

Estimates (measured on the default plant, ``bench/sweep.py``):

- design: about 400 bytes per trial for its spec and key, held for the whole sweep;
- simulation: per trial simulated at once, ``K (4 m + 6 p) 8`` bytes for K samples, m inputs
  and p outputs (commands, deviations, the copies screening and encoding make);
- storage: about 1.1 bytes per stored value (float32, shuffled and compressed; 18-32 kB per
  600-s trial of 6,001 samples x 5 values), plus 1 kB of rows per trial.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from lim.core.base.errors import BadInput

SPEC_BYTES = 400
STORED_BYTES_PER_VALUE = 1.1
ROW_BYTES = 1000
SIMULATED_TOGETHER = 256
"""Most trials the simulator holds in memory at once
(:data:`lim.core.sim.simulate.CHUNK_TRIALS`)."""

MEMORY_SHARE = 0.8
"""Refuse work estimated above this share of the memory available now."""


@dataclass(frozen=True)
class SweepEstimate:
    """What a sweep needs [bytes]."""

    trials: int
    memory_bytes: int
    storage_bytes: int

    def describe(self) -> str:
        return (f"{self.trials:,} trials need about {_size(self.memory_bytes)} of memory and "
                f"{_size(self.storage_bytes)} of disk")


def _size(n: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n:.0f} B"


def available_memory_bytes() -> int:
    """Memory available to new work now (``MemAvailable`` on Linux)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:  # not a database: safe to open
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 2**62  # unknown: do not refuse on memory


def estimate_sweep(n_trials: int, n_samples: int, n_inputs: int, n_outputs: int = 3
                   ) -> SweepEstimate:
    """Memory and disk a sweep of ``n_trials`` trials of ``n_samples`` samples needs."""
    together = min(max(int(n_trials), 0), SIMULATED_TOGETHER)
    per_trial = n_samples * (4 * n_inputs + 6 * n_outputs) * 8
    memory = n_trials * SPEC_BYTES + max(together, 1) * per_trial
    storage = n_trials * (n_samples * (n_inputs + n_outputs) * STORED_BYTES_PER_VALUE
                          + ROW_BYTES)
    return SweepEstimate(int(n_trials), int(memory), int(storage))


def check_memory(n_bytes: float, what: str, advice: str, param: str | None = None) -> None:
    """Refuse work estimated at ``n_bytes`` of memory above :data:`MEMORY_SHARE` of what is
    available now; the message starts with ``what`` and ends with ``advice``.

    Raises
    ------
    BadInput
        With the estimate and what the machine has.
    """
    have = available_memory_bytes()
    if n_bytes > MEMORY_SHARE * have:
        raise BadInput(f"{what} needs about {_size(n_bytes)} of memory; this machine has "
                       f"{_size(have)} available: {advice}", param=param)


def check_sweep(n_trials: int, n_samples: int, n_inputs: int, n_outputs: int = 3,
                db_path: str | os.PathLike | None = None, what: str = "the sweep",
                param: str | None = None) -> SweepEstimate:
    """Refuse a sweep that does not fit in memory, or on the disk of ``db_path``.

    Parameters
    ----------
    n_trials, n_samples : int
        Trials of the sweep and samples per trial (``duration_s / dt_s + 1``).
    n_inputs, n_outputs : int
    db_path : path, optional
        The database the trials go to (its folder's free space is checked); ``None``:
        nothing is stored.
    what : str
        Starts the message: what is too large, e.g. ``"60 s"``.
    param : str, optional
        The input to blame (the errors' ``param``), e.g. ``"duration_s"``.

    Raises
    ------
    BadInput
        With the estimate and what the machine has.
    """
    est = estimate_sweep(n_trials, n_samples, n_inputs, n_outputs)
    have = available_memory_bytes()
    if est.memory_bytes > MEMORY_SHARE * have:
        raise BadInput(f"{what}: {est.describe()}; this machine has {_size(have)} of memory "
                       f"available: use fewer seeds, cells or a shorter duration", param=param)
    if db_path is not None:
        folder = Path(db_path).resolve().parent
        if folder.is_dir():
            free = shutil.disk_usage(folder).free
            if est.storage_bytes > free:
                raise BadInput(f"{what}: {est.describe()}; {folder} has {_size(free)} free",
                               param=param)
    return est
