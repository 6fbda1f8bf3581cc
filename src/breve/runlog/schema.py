"""Signal schema of a run log and its Parquet column layout.

A signal is a name, a dtype (``float64``, ``int64`` or ``bool``) and a per-step shape (``()`` for a
scalar). Column layout in every segment file:

* ``step``: int64, the global step index (contiguous across segments, from 0);
* a scalar signal: one plain column of its dtype;
* an array signal of shape ``s``: one ``FixedSizeList<dtype>[prod(s)]`` column holding the C-order
  flattened value of each step, with the shape as JSON in the field metadata key ``shape``
  (also listed in the manifest ``schema``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from breve.runlog.errors import RecordSchemaError

DTYPES = {"f": "float64", "i": "int64", "u": "int64", "b": "bool"}
ARROW_TYPES = {"float64": pa.float64(), "int64": pa.int64(), "bool": pa.bool_()}
RESERVED_NAMES = frozenset({"step"})


@dataclass(frozen=True)
class SignalSpec:
    """One logged signal.

    Attributes:
        name: column name.
        dtype: ``"float64"``, ``"int64"`` or ``"bool"``.
        shape: per-step shape; ``()`` for a scalar.
    """

    name: str
    dtype: str
    shape: tuple[int, ...]

    @property
    def size(self) -> int:
        """Number of components per step (1 for a scalar)."""
        return math.prod(self.shape)

    def to_json(self) -> dict:
        return {"dtype": self.dtype, "shape": list(self.shape)}

    @classmethod
    def from_json(cls, name: str, obj: dict) -> SignalSpec:
        return cls(name, str(obj["dtype"]), tuple(int(n) for n in obj["shape"]))


def infer_signal(name: str, value) -> SignalSpec:
    """The :class:`SignalSpec` a first-record ``value`` fixes.

    Python ``bool``/``int``/``float`` and NumPy scalars give scalars; arrays keep their shape
    (a 0-d array is a scalar). Integer dtypes are stored as int64, floating dtypes as float64.
    """
    if not isinstance(name, str) or not name:
        raise RecordSchemaError(f"signal names must be non-empty strings, got {name!r}")
    if name in RESERVED_NAMES:
        raise RecordSchemaError(f"signal name '{name}' is reserved (the writer logs the step index itself)")
    arr = np.asarray(value)
    kind = arr.dtype.kind
    if kind not in DTYPES:
        raise RecordSchemaError(
            f"signal '{name}' has unsupported dtype {arr.dtype}; log float, int or bool values or arrays"
        )
    return SignalSpec(name, DTYPES[kind], tuple(int(n) for n in arr.shape))


def to_arrow(spec: SignalSpec, data: np.ndarray) -> tuple[pa.Field, pa.Array]:
    """Field and column for ``data`` of shape ``(n, *spec.shape)``."""
    arrow_type = ARROW_TYPES[spec.dtype]
    if spec.shape == ():
        return pa.field(spec.name, arrow_type, nullable=False), pa.array(np.ascontiguousarray(data), arrow_type)
    flat = pa.array(np.ascontiguousarray(data).reshape(-1), arrow_type)
    column = pa.FixedSizeListArray.from_arrays(flat, spec.size)
    meta = {"shape": json.dumps(list(spec.shape))}
    return pa.field(spec.name, column.type, nullable=False, metadata=meta), column


def from_arrow(spec: SignalSpec, column: pa.ChunkedArray | pa.Array) -> np.ndarray:
    """``(n, *spec.shape)`` array of ``spec.dtype`` from a segment column."""
    if isinstance(column, pa.ChunkedArray):
        column = column.combine_chunks()
    dtype = np.dtype(spec.dtype)
    if spec.shape == ():
        return column.to_numpy(zero_copy_only=False).astype(dtype, copy=False)
    if not pa.types.is_fixed_size_list(column.type) or column.type.list_size != spec.size:
        raise ValueError(f"column '{spec.name}' has type {column.type}, expected a list of {spec.size}")
    flat = column.flatten().to_numpy(zero_copy_only=False).astype(dtype, copy=False)
    return flat.reshape((len(column), *spec.shape))
