"""R9 fuzz (docs/reliability.md): random single mutations of a valid spec either load or raise
SpecError, nothing else.

The default run tries ``BREVE_FUZZ_EXAMPLES`` (200) mutations in a few seconds; a nightly job can
raise it (R9 of docs/reliability.md asks for 10 CPU-minutes). Each mutation replaces, deletes or adds one
key anywhere in the tree with a hostile value. The same is done to the default spec written in
the deprecated keys (``DEPRECATED_KEYS``), so that the renaming meets hostile input too.
"""

from __future__ import annotations

import copy
import math
import os
import warnings

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from breve.errors import SpecError
from breve.spec import MissionSpec, dump_spec, load_spec, load_spec_text
from breve.spec.loading import DEPRECATED_KEYS, SpecDeprecationWarning

EXAMPLES = int(os.environ.get("BREVE_FUZZ_EXAMPLES", "200"))
VALID = MissionSpec().model_dump(mode="json")


def _in_deprecated_keys(doc: dict) -> dict:
    """``doc`` with every key that has a deprecated spelling written in it."""
    doc = copy.deepcopy(doc)
    for old, (new, values) in DEPRECATED_KEYS.items():
        (old_section, old_key), (new_section, new_key) = old.split("."), new.split(".")
        value = doc[new_section].pop(new_key)
        old_value = {v: k for k, v in values.items()}[value] if values else value
        doc.setdefault(old_section, {})[old_key] = old_value
    return doc


LEGACY = _in_deprecated_keys(VALID)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


PATHS = [p for p in _paths(VALID) if p]
LEGACY_PATHS = [p for p in _paths(LEGACY) if p]
HOSTILE = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=40),
    st.lists(st.floats(allow_nan=True), max_size=4), st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
    st.sampled_from([0, -1, 1e-300, 1e300, "0.03", "", "nan", [], {}, math.nan, math.inf, -math.inf]),
)


def _mutate(path, how, value, base=VALID):
    doc = copy.deepcopy(base)
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    last = path[-1]
    if how == "replace":
        parent[last] = value
    elif how == "delete" and isinstance(parent, dict):
        del parent[last]
    elif isinstance(parent, dict):
        parent[f"{last}_typo"] = value
    else:
        parent[last] = value
    return doc


@settings(max_examples=EXAMPLES, deadline=5000, suppress_health_check=[HealthCheck.too_slow])
@given(path=st.sampled_from(PATHS), how=st.sampled_from(["replace", "delete", "add"]), value=HOSTILE)
def test_mutated_spec_loads_or_raises_spec_error(path, how, value):
    doc = _mutate(path, how, value)
    try:
        spec = load_spec(doc)
    except SpecError as exc:
        assert str(exc)  # a message, naming something
        return
    # Whatever loads must survive its own dump and reload unchanged.
    assert load_spec_text(dump_spec(spec)) == spec


def test_legacy_spec_is_the_default():
    with pytest.warns(SpecDeprecationWarning):
        assert load_spec(LEGACY) == MissionSpec()


@settings(max_examples=EXAMPLES, deadline=5000, suppress_health_check=[HealthCheck.too_slow])
@given(path=st.sampled_from(LEGACY_PATHS), how=st.sampled_from(["replace", "delete", "add"]), value=HOSTILE)
def test_mutated_legacy_spec_loads_or_raises_spec_error(path, how, value):
    doc = _mutate(path, how, value, LEGACY)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SpecDeprecationWarning)
        try:
            spec = load_spec(doc)
        except SpecError as exc:
            assert str(exc)
            return
    # The dump is in the new keys: it reloads unchanged and without a deprecation warning.
    with warnings.catch_warnings():
        warnings.simplefilter("error", SpecDeprecationWarning)
        assert load_spec_text(dump_spec(spec)) == spec


@pytest.mark.parametrize("text", ["a: [", "controller: {dt: }", "\t", "- 1\n- 2", "controller:\n  dt: 0.03\n  dt: 0.04",
                                  "plant: {dt: 0.007}", "simulation: {dt: 0.01}\ncontroller: {dt: 0.01}"])
def test_hostile_yaml_text_raises_spec_error(text):
    with pytest.raises(SpecError):
        load_spec_text(text)
