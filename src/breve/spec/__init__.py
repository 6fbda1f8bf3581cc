"""Mission specification: the typed schema (:mod:`.schema`) and its loading (:mod:`.loading`).

``load_spec(path_or_mapping, overrides)`` returns a validated, frozen :class:`MissionSpec`; every
problem is a :class:`~breve.errors.SpecError` naming the dotted key and ``file:line:col``.
"""

from breve.spec.loading import dump_spec, load_spec, load_spec_text, spec_hash
from breve.spec.schema import MissionSpec

__all__ = ["MissionSpec", "load_spec", "load_spec_text", "dump_spec", "spec_hash"]
