"""Guards on user input: what a spec, a robot file or a command line gets wrong is said before
(or instead of) a run that would silently mean something else.

Real files and real runs throughout (short missions on the reduced plant where a run is needed).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from breve.errors import SpecError
from breve.spec import load_spec, spec_hash

SPECS = Path(__file__).resolve().parents[1] / "specs"


# -- --set with a mapping value merges like extends ------------------------------------------------


def test_set_with_a_mapping_merges_into_the_section_like_extends(tmp_path):
    base = load_spec(SPECS / "inspection.yaml")
    over = load_spec(SPECS / "inspection.yaml", ["controller={dt: 0.01}"])
    assert over.controller.dt == 0.01
    # the keys the mapping does not give keep the file's values (they were silently null)
    assert over.controller.base.torque_limit == base.controller.base.torque_limit == 0.05
    assert over.controller.base.thrust_limit == base.controller.base.thrust_limit == 2.0
    assert over.controller.ee == base.controller.ee
    # exactly what a child file gives under extends (one merge)
    child = tmp_path / "child.yaml"
    child.write_text(f"extends: {SPECS / 'inspection.yaml'}\ncontroller:\n  dt: 0.01\n", encoding="utf-8")
    assert spec_hash(load_spec(child)) == spec_hash(over)


def test_set_with_a_nested_mapping_and_into_a_list_item():
    base = load_spec(SPECS / "inspection.yaml")
    over = load_spec(SPECS / "inspection.yaml", ["controller={base: {torque_limit: 0.1}}",
                                                 "metrics.gates[0]={limit: 0.5}"])
    assert over.controller.base.torque_limit == 0.1
    assert over.controller.base.thrust_limit == 2.0 and over.controller.base.gains == base.controller.base.gains
    g0, b0 = over.metrics.gates[0], base.metrics.gates[0]
    assert g0.limit == 0.5 and (g0.name, g0.signal, g0.reduction, g0.op) == (b0.name, b0.signal, b0.reduction, b0.op)


def test_a_bad_value_inside_a_merged_mapping_is_blamed_on_the_override():
    with pytest.raises(SpecError) as info:
        load_spec(SPECS / "inspection.yaml", ["controller={dt: fast}"])
    assert info.value.key == "controller.dt" and info.value.location == "--set"
