"""Renamed: the controller's damping laws are :mod:`breve.damping_laws` (``DampingLaw``,
``get_damping_law``, ``LAW_NAMES``). This alias keeps old imports working for one release and warns.

"Integrator" now means only the plant's numerical integrator (``plant.integrator``).
"""

import warnings

from breve.damping_laws import *  # noqa: F401,F403
from breve.damping_laws import LAW_NAMES, DampingLaw, get_damping_law

warnings.warn("breve.integrators is now breve.damping_laws (Integrator -> DampingLaw, get_integrator -> "
              "get_damping_law, INTEGRATORS -> LAW_NAMES)", DeprecationWarning, stacklevel=2)

Integrator = DampingLaw
get_integrator = get_damping_law
INTEGRATORS = LAW_NAMES
