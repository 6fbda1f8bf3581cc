"""What a part of the mission carries from one control period to the next (:class:`Carries`).

Kept apart from :mod:`breve.sim.state` (the whole mission's state) so that every part can declare
its state without importing the simulation.
"""

from __future__ import annotations

import copy


class Carries:
    """A part of the mission whose attributes named in ``CARRIED`` carry from one period to the next."""

    CARRIED: tuple[str, ...] = ()

    def carried_state(self) -> dict:
        """A deep copy of the carried attributes, by name."""
        return {name: copy.deepcopy(getattr(self, name)) for name in self.CARRIED}

    def load_carried_state(self, state: dict) -> None:
        """Put back (copies of) what :meth:`carried_state` took.

        Raises:
            ValueError: ``state`` lacks one of the carried names (a state of another part).
        """
        missing = [name for name in self.CARRIED if name not in state]
        if missing:
            raise ValueError(f"{type(self).__name__}: the state lacks {missing}")
        for name in self.CARRIED:
            setattr(self, name, copy.deepcopy(state[name]))
