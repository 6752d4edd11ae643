"""Many vehicles through the monitor kernel in one numba call: a parallel loop over vehicles.

Each vehicle keeps its own :class:`~vids.pipeline.kernel.KernelState`, configuration
and samples; :func:`run_fleet` packs them into flat arrays with offsets and runs
:func:`vids.pipeline.kernel.run` (the very kernel of :meth:`vids.Model.detect`) for
every vehicle inside a ``prange`` loop, so the vehicles run on all cores at once
and each one's outputs are bit for bit those of its own ``detect`` (one vehicle's
arithmetic never depends on another's; a test checks the equality).

All vehicles' arrays live in one flat arena, each vehicle's parts on their own
cache lines (:class:`FleetState`); vehicles may have different models (window
length, lead and MLP size only change the lengths of their parts).  The loop
hands out one vehicle at a time, so a thread that finishes a short drive takes
the next one.

Examples
--------
>>> import numpy as np
>>> offsets(np.array([3, 0, 2]))
array([0, 3, 3, 5])
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange

from vids.model.inputs import N_IN
from vids.pipeline import kernel as K


def offsets(lengths) -> np.ndarray:
    """``[0, l0, l0 + l1, ...]``: where each piece starts in a flat array (and where the last ends)."""
    return np.concatenate([[0], np.cumsum(np.asarray(lengths, dtype=np.int64))]).astype(np.int64)


#: the parts of a vehicle's block in :attr:`FleetState.arena`, in order: the
#: :class:`~vids.pipeline.kernel.KernelState` arrays, then ``cfg`` and ``mats``
PARTS = ("fs", "P", "acc", "ring", "theta", "opt", "featq", "work", "smat", "sig", "cfg", "mats")
#: every part starts on a 64-byte cache line (8 floats): two threads stepping neighbouring
#: vehicles never write to the same line (no false sharing)
ALIGN = 8


def _aligned(n: int) -> int:
    return -(-int(n) // ALIGN) * ALIGN


@dataclass
class FleetState:
    """The kernel state, configuration and matrices of ``n`` vehicles in one flat ``arena``.

    Vehicle ``i``'s part ``PARTS[j]`` is ``arena[start[i, j]:start[i, j] + size[i, j]]``
    (its array flattened; the kernel reshapes it back), each part cache-line aligned.
    Sizes may differ between vehicles (window, lead and MLP size of their models).
    """

    arena: np.ndarray
    start: np.ndarray
    size: np.ndarray

    @classmethod
    def pack(cls, states, cfgs, mats) -> "FleetState":
        """Copy ``states`` (:class:`~vids.pipeline.kernel.KernelState`, one per vehicle) and each
        vehicle's ``cfg`` and ``mats`` (:meth:`vids.Model.kernel_config`) into one arena."""
        states, cfgs, mats = list(states), list(cfgs), list(mats)
        if not states or not len(states) == len(cfgs) == len(mats):
            raise ValueError("a fleet needs at least one vehicle, and one cfg and mats per state")
        pieces = [[getattr(st, name) for name in PARTS[:-2]] + [c, m] for st, c, m in zip(states, cfgs, mats)]
        for parts in pieces:
            theta, opt = parts[PARTS.index("theta")], parts[PARTS.index("opt")]
            if opt.size != 2 * theta.size:
                raise ValueError("every state's Adam moments must be twice its MLP weights long")
        size = np.array([[np.asarray(a).size for a in parts] for parts in pieces], dtype=np.int64)
        start = offsets([_aligned(z) for z in size.ravel()])[:-1].reshape(size.shape)
        total = int(start[-1, -1] + _aligned(size[-1, -1]))
        buf = np.zeros(total + ALIGN)
        shift = (-(buf.ctypes.data // 8)) % ALIGN  # the arena itself starts on a cache line
        arena = buf[shift:shift + total]
        for i, parts in enumerate(pieces):
            for j, a in enumerate(parts):
                arena[start[i, j]:start[i, j] + size[i, j]] = np.asarray(a, dtype=np.float64).ravel()
        return cls(arena, start, size)

    def __len__(self) -> int:
        return len(self.start)

    def part(self, i: int, name: str) -> np.ndarray:
        """Vehicle ``i``'s part ``name``, flat (a view into the arena)."""
        j = PARTS.index(name)
        return self.arena[self.start[i, j]:self.start[i, j] + self.size[i, j]]


@njit(parallel=True, cache=True, error_model="numpy")
def _run_fleet(arena, start, size, samples, at, out):
    for i in prange(start.shape[0]):
        a, z = start[i], size[i]
        K.run(arena[a[0]:a[0] + z[0]],
              arena[a[1]:a[1] + z[1]].reshape((3, 3)),
              arena[a[2]:a[2] + z[2]],
              arena[a[3]:a[3] + z[3]].reshape((z[3] // 3, 3)),
              arena[a[4]:a[4] + z[4]],
              arena[a[5]:a[5] + z[5]],
              arena[a[6]:a[6] + z[6]].reshape((z[6] // N_IN, N_IN)),
              arena[a[7]:a[7] + z[7]],
              arena[a[8]:a[8] + z[8]].reshape((z[8] // 9, 3, 3)),
              arena[a[9]:a[9] + z[9]].reshape((2, 7, 3)),
              arena[a[10]:a[10] + z[10]],
              arena[a[11]:a[11] + z[11]].reshape((3, 3, 3)),
              samples[at[i]:at[i + 1]], out[at[i]:at[i + 1]])


_ONE_AT_A_TIME = threading.Lock()


def run_fleet(state: FleetState, samples: np.ndarray, at: np.ndarray, threads: int | None = None) -> np.ndarray:
    """Run every vehicle of ``state`` (mutated) over its samples; the ``(total, OUT_SIZE)`` outputs.

    Parameters
    ----------
    state : FleetState
        The vehicles' kernel states, configurations and matrices.
    samples : numpy.ndarray
        ``(total, 7)`` rows in :data:`vids.pipeline.kernel.SAMPLE_COLUMNS` order, vehicle ``i``'s
        rows at ``at[i]:at[i + 1]``.
    at : numpy.ndarray
        ``n + 1`` row offsets (:func:`offsets` of the vehicles' sample counts).
    threads : int, optional
        numba threads for this call (default: numba's setting, all cores).
    """
    samples = np.ascontiguousarray(samples, dtype=np.float64)
    at = np.ascontiguousarray(at, dtype=np.int64)
    if samples.ndim != 2 or samples.shape[1] != len(K.SAMPLE_COLUMNS):
        raise ValueError(f"samples must be (n, {len(K.SAMPLE_COLUMNS)}), got {samples.shape}")
    if len(at) != len(state) + 1 or at[0] != 0 or at[-1] != len(samples) or np.any(np.diff(at) < 0):
        raise ValueError("at must be n_vehicles + 1 non-decreasing offsets from 0 to the number of samples")
    out = np.empty((len(samples), K.OUT_SIZE))
    # one call at a time per process: it uses every thread it is given already, and numba's
    # workqueue threading layer must not be entered from two threads at once
    with _ONE_AT_A_TIME:
        before = numba.get_num_threads()
        if threads is not None:
            numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
        try:
            # chunks of one vehicle: a thread that finishes a short drive takes the next vehicle
            with numba.parallel_chunksize(1):
                _run_fleet(state.arena, state.start, state.size, samples, at, out)
        finally:
            numba.set_num_threads(before)
    return out
