"""The damping law a controller spec asks for (``controller.damping`` and its options).

Kept apart from the digital controller so that the tuning (which the law's gains call) reads it
without importing the controller.
"""

from __future__ import annotations

from breve.damping_laws import DampingLaw, get_damping_law


def damping_law(controller_spec) -> DampingLaw:
    """The reduced step behind ``controller.damping`` (with ``controller.damping_options``).

    Raises:
        SpecError: an unknown option (key ``controller.damping_options.<opt>``).
    """
    return get_damping_law(controller_spec.damping_law_name, **controller_spec.damping_options)
