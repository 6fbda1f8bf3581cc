"""Arrays handed to the compiled kernels.

Numba compiles a kernel again for every new argument type, and a read-only array is a type of
its own: a run log's arrays (:mod:`breve.runlog.reader` hands them out read-only) or a kept path
table's (:mod:`breve._kept`) would make a diagnostic or a first mission compile kernels that the
warm-up compiled already for writable ones (seconds, by surprise).
"""

from __future__ import annotations

import numpy as np


def kernel_floats(x) -> np.ndarray:
    """``x`` as a float64 array the kernels were compiled for: itself when it is one and
    writable, else a (writable) copy. The values are unchanged."""
    a = np.asarray(x, dtype=float)
    return a if a.flags.writeable else a.copy()
