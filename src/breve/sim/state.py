"""The mission's discrete state as one value: :class:`MissionState`, and how each part carries its own.

Everything that carries from one control period to the next is in a :class:`MissionState`: the
loop's own (the step index, ``q``, ``v``, the wheels' last measurement, the held null basis, the
last keep-out reading, whether the stability warning was given) and each part's, under its name
(``controller``, ``plant``, ``guidance``, ``noise``, ``coverage``, ``resources``, ``keep_out``).
A part declares what it carries as attribute names (:class:`breve.carried.Carries`); its state is a deep copy
of them, so a state taken is never changed by the steps that follow, and restoring one puts
copies back (the same state can be restored many times: the period map, a resumed run).

A state is written beside each published segment of the run log (:meth:`MissionState.to_bytes`)
and read back by ``breve run --resume`` (:meth:`MissionState.from_bytes`). The bytes are a
pickle read through an unpickler that builds only numpy arrays, numpy's random generators,
builtin containers and the few plain-data classes of breve's that the parts carry (a list), so a
state file cannot build or call anything else.
"""

from __future__ import annotations

import io
import pickle
from dataclasses import dataclass, field

import numpy as np

#: Format of the state bytes; a resume refuses another.
STATE_FORMAT = 1


@dataclass
class MissionState:
    """The whole discrete state of a mission at the start of a control period.

    Attributes:
        step: the index of the period about to run (``t = step * dt``).
        q, v: (nq,), (nv,) the robot's state.
        wheels: (n_w,) the wheels' momenta as the plant last reported them [N m s] (bus
            hardware), or None.
        null_basis: the null-space basis held near a singularity (redundant arms), or None.
        keep_out_record: the last keep-out reading (held between updates).
        warned: whether the stability warning was given.
        parts: each part's ``carried_state()`` (:class:`breve.carried.Carries`), by part name.
    """

    step: int
    q: np.ndarray
    v: np.ndarray
    wheels: np.ndarray | None
    null_basis: np.ndarray | None
    keep_out_record: dict
    warned: bool
    parts: dict = field(default_factory=dict)

    def to_bytes(self) -> bytes:
        """The state as bytes (see the module docstring); :meth:`from_bytes` reads them back."""
        return pickle.dumps({"format": STATE_FORMAT, "state": self}, protocol=5)

    @staticmethod
    def from_bytes(data: bytes) -> MissionState:
        """Read :meth:`to_bytes`' bytes.

        Raises:
            ValueError: not a mission state of this format, or a class outside the allowed ones.
        """
        try:
            doc = _StateUnpickler(io.BytesIO(data)).load()
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, TypeError) as exc:
            raise ValueError(f"not a breve mission state: {exc}") from None
        if not isinstance(doc, dict) or doc.get("format") != STATE_FORMAT or not isinstance(doc.get("state"),
                                                                                            MissionState):
            raise ValueError(f"not a breve mission state of format {STATE_FORMAT}")
        return doc["state"]


#: Everything a state may name: numpy's arrays, scalars and random generators (and the functions
#: numpy pickles them with), builtin containers, and breve's own plain-data classes that parts
#: carry. Nothing else can be built or called; a part that comes to carry another class must be
#: added here (tests/test_resume.py pickles real states against this list).
_ALLOWED = frozenset({
    ("builtins", n) for n in ("dict", "list", "tuple", "set", "frozenset", "complex", "float", "int", "bool",
                              "slice", "bytearray")
} | {
    ("copyreg", "_reconstructor"),
    ("breve.sim.state", "MissionState"),
    ("breve.control.digital", "ActuatorCommand"),
    ("breve.hardware.allocation", "BusCommand"),
    ("breve.sim.uncertainty", "NoiseSample"),
    ("breve.navigation.sensors", "Gyro"),
    ("breve.navigation.attitude", "AttitudeMEKF"),
    ("breve.navigation.translation", "RelativeKF"),
    ("breve.navigation.delayed", "LateFusion"),
    ("breve.navigation.delayed", "InFlight"),
})
_NUMPY_MODULES = ("numpy", "numpy.core.multiarray", "numpy._core.multiarray", "numpy._core.numeric",
                  "numpy.core.numeric", "numpy.random._pickle", "numpy.random._generator", "numpy.random._pcg64",
                  "numpy.random.bit_generator")
_NUMPY_NAMES = frozenset({"ndarray", "dtype", "Generator", "PCG64", "SeedSequence", "_reconstruct", "scalar",
                          "_frombuffer", "__generator_ctor", "__bit_generator_ctor"})


class _StateUnpickler(pickle.Unpickler):
    """Builds only what :data:`_ALLOWED` and numpy's array and generator rebuilders name."""

    def find_class(self, module: str, name: str):
        numpy_ok = module == "numpy.dtypes" or (module in _NUMPY_MODULES and (
            name in _NUMPY_NAMES or name.startswith("__pyx_unpickle_")))
        if (module, name) in _ALLOWED or numpy_ok:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"a mission state may not name {module}.{name}")
