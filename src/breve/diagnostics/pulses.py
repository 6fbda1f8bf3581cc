"""The thrusters' pulse train in a run's log: does the pulse modulation alternate?

On the bus hardware (:mod:`breve.hardware`) a thruster cannot fire less than its minimum on-time,
and the remainder modulation fires a small wanted impulse whole once the carried remainder
reaches that minimum: the force fired over a period is then the law's force quantised to the
minimum impulse bit, on one period and off the next. That alternation is real (the plant feels
it) but it is neither the controller's sampling nor the plant's integration, and the loop's
period map does not see it: the map differentiates the allocation with the modulation smoothed
(:meth:`breve.hardware.allocation.Allocator.smooth`), a linear law without its on/off decisions.

The evidence read here is the fired force's per-period jumps (``thrust_B``, the mean force the
thrusters gave over each period, bus frame): alternating (lag-1 below -0.5 on some bus axis) and
large against the force's own RMS. Measured on the reference mission's first 120 s (the doctor's
window, 60-120 s): lag-1 -0.87 on the bus z axis, jumps 0.20 N RMS per period against a force of
0.13 N RMS; the same run with ``bus.allocation.modulation: none``: lag-1 +1.00, jumps 1.0e-4 N
against 0.079 N (tests/test_doctor_mechanisms.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from breve.diagnostics.signals import lag1

#: The fired force alternates when the lag-1 of its jumps on some bus axis is below this (as a
#: jump direction's period-2 test, :data:`breve.diagnostics.diagnose.PERIOD2_LAG1`) ...
ALTERNATING_LAG1 = -0.5
#: ... and its jump RMS is at least this share of the force's RMS in the window (measured 1.5
#: on the reference mission's pulses; 1.3e-3 without the modulation).
JUMP_SHARE = 0.05
#: A period "modulated": the modulation left a bus torque residual above this [N m] (it is
#: 1e-18 when the thrusters fire what the allocation asks).
MODULATED_TORQUE = 1e-9


@dataclass(frozen=True)
class PulseEvidence:
    """The fired force's alternation over a diagnosis window.

    Attributes:
        modulation: ``bus.allocation.modulation`` of the run (``remainder`` or ``none``).
        axis: the bus axis (0, 1, 2) whose fired-force jumps alternate most.
        lag1: the lag-1 of that axis's per-period jumps (-1: on, off, on...).
        jump_rms: RMS of the fired force's per-period jumps [N] (norm over the axes).
        thrust_rms: RMS of the fired force [N] (norm over the axes).
        modulated_share: share of the window's periods with a modulation torque residual.
    """

    modulation: str
    axis: int
    lag1: float
    jump_rms: float
    thrust_rms: float
    modulated_share: float

    @property
    def alternates(self) -> bool:
        return self.lag1 < ALTERNATING_LAG1 and self.jump_rms >= JUMP_SHARE * self.thrust_rms

    def as_dict(self) -> dict:
        return dict(self.__dict__) | {"alternates": self.alternates}


def pulse_evidence(reader, spec, idx: np.ndarray) -> PulseEvidence | None:
    """The pulse train over the window ``idx`` (logged step indices) of a run on bus hardware, or
    None (the idealised bus, or a window too short for a lag-1)."""
    if not spec.bus.enabled or len(idx) < 4 or "thrust_B" not in reader.signals():
        return None
    F = np.asarray(reader.signal("thrust_B"), dtype=float)[idx]
    jumps = np.diff(F, axis=0)
    lags = [lag1(jumps[:, i]) for i in range(3)]
    axis = int(np.argmin(lags))
    residual = np.asarray(reader.signal("modulation_torque_residual"), dtype=float)[idx]
    return PulseEvidence(
        modulation=spec.bus.allocation.modulation, axis=axis, lag1=float(lags[axis]),
        jump_rms=float(np.sqrt(np.mean(np.sum(jumps ** 2, axis=1)))),
        thrust_rms=float(np.sqrt(np.mean(np.sum(F ** 2, axis=1)))),
        modulated_share=float(np.mean(residual > MODULATED_TORQUE)))
