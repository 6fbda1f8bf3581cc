"""Measurements that arrive late: fused at the time they were taken, by re-running the filter.

A sensor with latency ``L`` control periods hands the filter at period ``k`` the sample it took
at ``j = k - L``. Fusing it as if it were taken at ``k`` compares the estimate at ``k`` with the
truth at ``j``: on a bus turning at 0.56 deg/s a 0.1 s latency is a 200 arcsec error, 33 times a
star tracker's noise, and the filter turns inconsistent (tests/test_navigation.py measures it).

:class:`LateFusion` fuses it at ``j`` instead (the "filter recalculation" of Bar-Shalom, Li and
Kirubarajan, *Estimation with Applications to Tracking and Navigation*, 2001, sec. 10.4.4, the
out-of-sequence measurement done exactly): it keeps, for the last ``horizon`` periods, every
operation it applied (propagations with their inputs, updates with their measurements) and the
filter's state before each; a late update goes back to the state at ``j`` (after the propagation
into ``j``), is applied there, and the operations after it are applied again in order. For a
linear filter this is the estimate an on-time measurement would have given; for the MEKF it is
so to the linearisation (the replayed propagations re-linearise about the corrected estimate).
What it costs: ``L`` re-applied propagations per late sample.

With ``horizon`` 0 nothing is kept and every call goes straight to the filter (the same
floating-point operations as calling it directly).

The filter needs ``snapshot()`` (a copy of its state) and ``restore(snapshot)``.
"""

from __future__ import annotations

from bisect import bisect_right

#: The order of two operations at one period: the propagation into ``k`` comes before the
#: updates on samples taken at ``k``.
PROPAGATE, UPDATE = 0, 1


class LateFusion:
    """A filter whose updates may be taken up to ``horizon`` periods before they are applied.

    Args:
        filter: the filter (an :class:`~breve.navigation.attitude.AttitudeMEKF` or a
            :class:`~breve.navigation.translation.RelativeKF`), advanced in place.
        horizon: the largest latency fed to it [control periods].
    """

    def __init__(self, filter, horizon: int):
        self.filter = filter
        self.horizon = int(horizon)
        #: ``(k, order, method, args, state before)`` of the kept operations, in time order
        self.history: list[tuple] = []

    def propagate(self, k: int, *args) -> None:
        """``filter.propagate(*args)``: the propagation into period ``k`` (the latest period)."""
        self._append(k, PROPAGATE, "propagate", args)
        horizon = k - self.horizon
        while self.history and self.history[0][0] <= horizon:
            self.history.pop(0)

    def update(self, k_taken: int, *args):
        """``filter.update(*args)`` on a sample taken at period ``k_taken``; returns what the
        filter's update returns, computed at ``k_taken`` (its innovation is the one the sample
        would have had on time)."""
        if not self.horizon:
            return self.filter.update(*args)
        keys = [(k, order) for k, order, *_ in self.history]
        at = bisect_right(keys, (k_taken, UPDATE))
        if not at and self.history and self.history[0][0] > k_taken + 1:   # its state was let go
            raise ValueError(f"a sample taken at period {k_taken} is older than the {self.horizon} periods kept")
        later = self.history[at:]
        if later:
            self.filter.restore(later[0][4])
        del self.history[at:]
        result = self._append(k_taken, UPDATE, "update", args)
        for k, order, method, again, _ in later:
            self._append(k, order, method, again)
        return result

    def _append(self, k: int, order: int, method: str, args: tuple):
        if self.horizon:
            self.history.append((k, order, method, args, self.filter.snapshot()))
        return getattr(self.filter, method)(*args)


class InFlight:
    """Samples taken but not yet delivered: each is due ``latency`` periods after it was taken.

    Args:
        latency: the sensor's latency [control periods].
    """

    def __init__(self, latency: int):
        self.latency = int(latency)
        #: ``(period due, period taken, sample)`` in the order taken
        self.samples: list[tuple] = []

    def put(self, k_taken: int, sample) -> None:
        self.samples.append((k_taken + self.latency, k_taken, sample))

    def due(self, k: int) -> list[tuple]:
        """``(period taken, sample)`` of every sample due by period ``k``, oldest first; they
        leave the queue."""
        n = 0
        while n < len(self.samples) and self.samples[n][0] <= k:
            n += 1
        out = [(taken, sample) for _, taken, sample in self.samples[:n]]
        del self.samples[:n]
        return out
