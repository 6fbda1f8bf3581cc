"""Mission-spec loading: round trip, layering, overrides, error messages, bad-input corpus (R9 of
docs/reliability.md)."""

from __future__ import annotations

import json
import re
import warnings
from functools import reduce
from pathlib import Path

import pytest
import yaml

from conftest import SPECS

from breve.errors import SpecError
from breve.spec import MissionSpec, dump_spec, load_spec, load_spec_text, spec_hash
from breve.spec.loading import DEPRECATED_KEYS, SpecDeprecationWarning

CORPUS = Path(__file__).parent / "spec_corpus"
VALID = CORPUS / "valid.yaml"
BAD = sorted(p for p in CORPUS.glob("*.yaml") if p != VALID)


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def raises(fn, *args, **kwargs) -> SpecError:
    with pytest.raises(SpecError) as info:
        fn(*args, **kwargs)
    return info.value


def no_deprecation(fn, *args, **kwargs):
    """``fn(...)``, failing if it warns that a deprecated key was used."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", SpecDeprecationWarning)
        return fn(*args, **kwargs)


def get(spec, dotted: str):
    return reduce(getattr, dotted.split("."), spec)


# A spec with every leaf different from its default (checked by test_non_default_fixture),
# except plant.model: the reduced plant excludes plant.dt, plant.integrator, plant.backend and
# controller.delay, so it has its own fixture (NON_DEFAULT_REDUCED).
NON_DEFAULT = {
    "name": "everything-changed",
    "simulation": {"duration": 42.5, "termination": "duration", "seed": 123},
    "robot": {"model": "ur5_box", "bus_frame": "base_link", "ee_frame": "tool0", "camera_frame": "cam",
              "initial_arm": [0.5, -1.0, 1.0, -0.5, 0.25, 1e-3]},
    "target": {"mesh": "meshes/asteroid.obj", "radius": 2.5, "recentre": True},
    "inspection": {"enabled": False, "mark_every": 3,
                   "camera": {"h_fov_deg": 40.0, "v_fov_deg": 30.0, "n_rays_h": 32, "n_rays_v": 24,
                              "near": 0.1, "far": 2.0}},
    "keep_out": {"enabled": True, "distance": 0.5, "every": 2},
    "uncertainty": {"enabled": True, "camera_position_std": 0.01, "camera_angle_std": 0.002,
                    "state_position_std": 0.003, "state_velocity_std": 0.001, "force_std": 0.05},
    "guidance": {
        "orbit": {"clearance": 0.5, "revolutions": 2.5, "tilt": -0.3, "cruise_speed": 0.2, "max_acceleration": 0.01},
        "startup": {"ramp_time": 0.0},
        "lookahead": 0.75,
        "camera": {"standoff": 0.4},
    },
    "controller": {
        "dt": 0.005,
        "damping": "explicit_substeps",
        "damping_options": {"rtol": 1e-9, "substeps": 10, "scheme": "yes", "adaptive": True},
        "delay": 1,
        "mode": "com",
        "com": {"K": 0.0, "D": 3.5, "F_max": 0.75},
        "base": {"gains": {"K": [1.0, 2.0, 3.0], "D": 0.0}, "derate": {"gain": True}, "torque_limit": 0.02,
                 "thrust_limit": 0.5},
        "ee": {
            "gains": {"K_pos": 5.0, "K_rot": [0.5, 0.5, 2.0], "D_pos": [1.0, 2.0, 3.0], "D_rot": 0.05},
            "integral": {"enabled": True, "K_i": 1.25, "limit": 0.5},
        },
        "conditioning": {"low": 0.0, "high": 1e-3, "floor": 1.0},
        "reconstruction": {"onset": 0.1, "lambda_max": 0.0},
        "v_max": 1.5,
        "joint_limit_clip": False,
    },
    "plant": {"model": "multibody", "backend": "mujoco", "dt": 0.001, "integrator": "implicitfast",
              "momentum_projection": False},
    "logging": {"segment_steps": 1, "out_dir": "/tmp/runs with spaces"},
    "metrics": {
        "window_start": 0.0,
        "gates": [
            {"name": "g1", "signal": "pe_err", "reduction": "rms", "threshold": 0.5, "op": ">=", "limit": -1.0,
             "unit": "m", "label": "a: label with 'quotes' and # hash"},
            {"name": "g2", "signal": "on", "reduction": "frac_above", "threshold": 2.0},
        ],
    },
    "resources": {"isp": 70.0, "wheel_capacity": None},
}


NON_DEFAULT_REDUCED = {
    **NON_DEFAULT,
    "controller": {**NON_DEFAULT["controller"], "delay": 0},
    "plant": {"model": "reduced", "momentum_projection": False},
}


def leaves(value, prefix=""):
    """(dotted path, value) of every leaf; free-form mappings (controller.damping_options) are leaves."""
    if isinstance(value, dict) and prefix != "controller.damping_options":
        for k, v in value.items():
            yield from leaves(v, f"{prefix}.{k}" if prefix else k)
    else:
        yield prefix, value


# --------------------------------------------------------------------------------------------
# Round trip, dump, hash
# --------------------------------------------------------------------------------------------


def test_default_round_trip():
    spec = MissionSpec()
    assert load_spec_text(dump_spec(spec)) == spec
    assert load_spec({}) == spec


def test_non_default_fixture_differs_everywhere():
    default = dict(leaves(MissionSpec().model_dump(mode="json")))
    given = dict(leaves(MissionSpec.model_validate(NON_DEFAULT).model_dump(mode="json")))
    assert given.keys() == default.keys()
    same = [k for k in default if given[k] == default[k]]
    assert same == ["plant.model"]
    reduced = dict(leaves(MissionSpec.model_validate(NON_DEFAULT_REDUCED).model_dump(mode="json")))
    assert reduced["plant.model"] != default["plant.model"]


@pytest.mark.parametrize("fixture", [NON_DEFAULT, NON_DEFAULT_REDUCED], ids=["multibody", "reduced"])
def test_non_default_round_trip(fixture):
    spec = no_deprecation(load_spec, fixture)
    text = dump_spec(spec)
    back = no_deprecation(load_spec_text, text)
    assert back == spec
    # types survive too (int stays int in the options union, list stays list)
    assert back.controller.damping_options == {"rtol": 1e-9, "substeps": 10, "scheme": "yes", "adaptive": True}
    assert type(back.controller.damping_options["substeps"]) is int
    assert back.controller.base.gains.K == [1.0, 2.0, 3.0]
    assert dump_spec(back) == text


def test_dump_is_block_style_in_schema_order():
    text = dump_spec(load_spec(NON_DEFAULT))
    assert "{" not in text and "[" not in text
    top = [line.split(":")[0] for line in text.splitlines() if line and not line.startswith(" ")]
    # the idealised bus's section (no bus.thrusters, no bus.wheels) and navigation off are left out of the dump
    assert top == [f for f in MissionSpec.model_fields if f not in ("bus", "navigation")]
    doc = yaml.safe_load(text)
    assert list(doc["simulation"]) == ["duration", "termination", "seed"]
    assert list(doc["controller"])[:5] == ["dt", "damping", "damping_options", "delay", "mode"]
    assert list(doc["plant"]) == ["model", "backend", "dt", "integrator", "momentum_projection"]
    assert list(doc["controller"]["base"]) == ["gains", "derate", "torque_limit", "thrust_limit"]


def test_spec_hash():
    a, b = MissionSpec(), load_spec_text(dump_spec(MissionSpec()))
    h = spec_hash(a)
    assert re.fullmatch(r"[0-9a-f]{64}", h)
    assert spec_hash(b) == h
    assert spec_hash(load_spec({}, ["simulation.seed=1"])) != h
    # independent of the order the keys were written in
    x = load_spec({"controller": {"delay": 1, "dt": 0.01}, "plant": {"dt": 0.005}, "name": "n"})
    y = load_spec({"name": "n", "plant": {"dt": 0.005}, "controller": {"dt": 0.01, "delay": 1}})
    assert spec_hash(x) == spec_hash(y)


# --------------------------------------------------------------------------------------------
# Sources
# --------------------------------------------------------------------------------------------


def test_sources(tmp_path):
    f = write(tmp_path / "m.yaml", "controller:\n  dt: 0.02\n")
    assert load_spec(f).controller.dt == 0.02
    assert load_spec(str(f)).controller.dt == 0.02
    assert load_spec_text(f.read_text()).controller.dt == 0.02
    spec = load_spec({"controller": {"dt": 0.02}})
    assert load_spec(spec) is spec
    changed = load_spec(spec, ["simulation.seed=5"])
    assert (changed.controller.dt, changed.simulation.seed) == (0.02, 5)


def test_str_is_a_path_not_yaml():
    err = raises(load_spec, "controller:\n  dt: 0.02\n")
    assert "load_spec_text" in str(err)
    err = raises(load_spec, "no/such/file.yaml")
    assert "not found" in str(err)


def test_exponent_floats_without_a_dot():
    # PyYAML's YAML 1.1 reads these as strings; the spec loader reads them as floats
    spec = load_spec_text("simulation:\n  duration: 2E+2\ncontroller:\n  dt: 1e-3\nplant:\n  dt: 5e-4\n")
    assert (spec.controller.dt, spec.simulation.duration, spec.plant.dt) == (1e-3, 200.0, 5e-4)
    assert load_spec_text("name: '1e-3'\n").name == "1e-3"
    assert load_spec_text(dump_spec(load_spec({"name": "1e-3"}))).name == "1e-3"


def test_dump_writes_the_pure_python_emitters_text():
    """dump_spec uses libyaml's emitter when PyYAML has it: the text must be the pure-Python
    emitter's, on the shipped specs and on names that need quoting, escaping or unicode."""
    from breve.spec import marks

    class PurePython(yaml.SafeDumper):
        pass

    PurePython.add_implicit_resolver("tag:yaml.org,2002:float", marks._EXP_FLOAT, marks._FLOAT_FIRST)
    PurePython.add_representer(str, marks._represent_str)
    specs = [load_spec(p) for p in sorted(SPECS.glob("*.yaml"))]   # the mission specs (campaigns/ apart)
    names = ["1e-3", "héllo wörld", "a\x85b", "x" * 200, "yes", "null", "  lead", "trail  ", "tab\there", "#hash",
             "a: b", "- dash", "multi\nline", "\u2028", "'q'", '"dq"', "0x1F", ".inf", "~", "ü" * 100]
    specs += [load_spec({"name": name}) for name in names]
    for spec in specs:
        pure = yaml.dump(spec.model_dump(mode="json"), Dumper=PurePython, sort_keys=False,
                         default_flow_style=False, allow_unicode=True)
        assert dump_spec(spec) == pure, spec.name


def test_a_dump_emits_only_the_sections_it_has_not_kept():
    """dump_spec keeps each top-level section's text by its content: the same spec with another
    seed emits its simulation section only (one new text kept; the reference spec has 14)."""
    from breve.spec import loading

    loading._SECTION_YAML = type(loading._SECTION_YAML)(64)
    first = dump_spec(load_spec(SPECS / "inspection.yaml"))
    n = len(loading._SECTION_YAML)
    second = dump_spec(load_spec(SPECS / "inspection.yaml", ["simulation.seed=11"]))
    assert n == len(yaml.safe_load(first)) == 14 and len(loading._SECTION_YAML) == n + 1
    assert [a for a, b in zip(first.splitlines(), second.splitlines()) if a != b] == ["  seed: 0"]


def test_merge_keys(tmp_path):
    text = "controller:\n  <<: {dt: 0.5, delay: 1}\n  dt: 0.25\n"
    spec = load_spec_text(text)
    assert (spec.controller.dt, spec.controller.delay) == (0.25, 1)


# --------------------------------------------------------------------------------------------
# Layering
# --------------------------------------------------------------------------------------------


@pytest.fixture
def layered(tmp_path):
    write(tmp_path / "base.yaml", (
        "name: base\n"
        "simulation:\n"
        "  duration: 100.0\n"
        "controller:\n"
        "  dt: 0.01\n"
        "  base:\n"
        "    gains:\n"
        "      K: [1.0, 2.0, 3.0]\n"
        "      D: 1.0\n"
        "metrics:\n"
        "  gates:\n"
        "    - {name: a, signal: pe_err, reduction: max}\n"
        "    - {name: b, signal: pc_err, reduction: max}\n"
    ))
    write(tmp_path / "mid.yaml", (
        "extends: base.yaml\n"
        "simulation:\n"
        "  seed: 4\n"
        "controller:\n"
        "  base:\n"
        "    gains:\n"
        "      K: 5.0\n"
        "metrics:\n"
        "  gates:\n"
        "    - {name: c, signal: s_min_J, reduction: final}\n"
    ))
    write(tmp_path / "sub" / "child.yaml", (
        "extends: ../mid.yaml\n"
        "name: child\n"
        "controller:\n"
        "  dt: 0.02\n"
    ))
    return tmp_path


def test_child_overrides_parent(layered):
    spec = load_spec(layered / "mid.yaml")
    assert spec.name == "base"
    assert (spec.controller.dt, spec.simulation.duration, spec.simulation.seed) == (0.01, 100.0, 4)
    # mappings merge recursively: D kept from the parent, K replaced
    assert (spec.controller.base.gains.K, spec.controller.base.gains.D) == (5.0, 1.0)


def test_lists_replace(layered):
    spec = load_spec(layered / "mid.yaml")
    assert [g.name for g in spec.metrics.gates] == ["c"]


def test_chained_extends(layered):
    spec = load_spec(layered / "sub" / "child.yaml")  # paths are relative to each file
    assert spec.name == "child"
    assert (spec.controller.dt, spec.simulation.duration, spec.simulation.seed) == (0.02, 100.0, 4)
    assert spec.controller.base.gains.K == 5.0
    assert [g.name for g in spec.metrics.gates] == ["c"]


def test_extends_cycle(tmp_path):
    write(tmp_path / "a.yaml", "extends: b.yaml\n")
    write(tmp_path / "b.yaml", "name: b\nextends: c.yaml\n")
    write(tmp_path / "c.yaml", "extends: a.yaml\n")
    err = raises(load_spec, tmp_path / "a.yaml")
    assert err.key == "extends"
    assert "cycle" in str(err)
    assert f"{tmp_path / 'c.yaml'}:1:10" in str(err)
    write(tmp_path / "self.yaml", "extends: self.yaml\n")
    assert "cycle" in str(raises(load_spec, tmp_path / "self.yaml"))


def test_extends_errors(tmp_path):
    err = raises(load_spec, write(tmp_path / "m.yaml", "name: x\nextends: missing.yaml\n"))
    assert err.key == "extends" and f"{tmp_path / 'm.yaml'}:2:10" in str(err)
    assert "does not exist" in str(err)
    err = raises(load_spec, write(tmp_path / "n.yaml", "extends: [a.yaml]\n"))
    assert err.key == "extends"


def test_location_is_the_file_the_value_came_from(tmp_path):
    write(tmp_path / "parent.yaml", "# parent\nsimulation:\n  duration: -5.0\n")
    child = write(tmp_path / "child.yaml", "extends: parent.yaml\n\n\ncontroller:\n  dt: fast\n")
    msg = str(raises(load_spec, child))
    assert f"{tmp_path / 'parent.yaml'}:3:13 simulation.duration" in msg
    assert f"{tmp_path / 'child.yaml'}:5:7 controller.dt" in msg


def test_child_value_replacing_parent_mapping_is_blamed_on_child(tmp_path):
    write(tmp_path / "parent.yaml", "controller:\n  base:\n    gains:\n      K: 1.0\n")
    child = write(tmp_path / "child.yaml", "extends: parent.yaml\ncontroller:\n  base: 3\n")
    err = raises(load_spec, child)
    assert err.key == "controller.base"
    assert err.location == f"{tmp_path / 'child.yaml'}:3:9"


# --------------------------------------------------------------------------------------------
# Overrides
# --------------------------------------------------------------------------------------------


def test_override_types():
    spec = no_deprecation(load_spec, {}, [
        "controller.dt=0.01",
        "simulation.seed=3",
        "controller.delay=1",
        "controller.joint_limit_clip=false",
        "controller.base.derate.gain=true",
        "controller.base.gains.K=[1,2,3]",
        "controller.base.thrust_limit=2",
        "controller.damping=explicit_substeps",
        "controller.damping_options.rtol=1e-6",
        "controller.damping_options.substeps=4",
        "plant.backend=mujoco",
        "plant.integrator=implicitfast",
        "plant.dt=0.005",
        "plant.momentum_projection=false",
        "robot.initial_arm=[0, 0, 0, 0, 0, 0]",
        "robot.bus_frame=bus",
        "robot.bus_frame=null",
        "name=a=b",
    ])
    assert spec.controller.dt == 0.01 and spec.simulation.seed == 3 and spec.controller.delay == 1
    assert spec.controller.joint_limit_clip is False and spec.controller.base.derate.gain is True
    assert spec.controller.base.gains.K == [1.0, 2.0, 3.0]
    assert spec.controller.base.thrust_limit == 2.0
    assert spec.controller.damping == "explicit_substeps"
    assert spec.controller.damping_options == {"rtol": 1e-6, "substeps": 4}
    assert type(spec.controller.damping_options["substeps"]) is int
    assert (spec.plant.backend, spec.plant.integrator, spec.plant.dt) == ("mujoco", "implicitfast", 0.005)
    assert spec.plant.momentum_projection is False
    assert spec.robot.initial_arm == [0.0] * 6
    assert spec.robot.bus_frame is None
    assert spec.name == "a=b"


def test_override_list_item():
    spec = load_spec({}, ["metrics.gates[0].limit=0.3"])
    default = MissionSpec().metrics.gates
    assert spec.metrics.gates[0].limit == 0.3
    assert spec.metrics.gates[1:] == default[1:]
    err = raises(load_spec, {}, ["metrics.gates[99].limit=0.3"])
    assert "out of range" in str(err) and err.location == "--set"


def test_override_beats_file(layered):
    spec = load_spec(layered / "sub" / "child.yaml", ["controller.dt=0.05", "controller.base.gains.D=[1, 1, 2]"])
    assert spec.controller.dt == 0.05
    assert spec.controller.base.gains.D == [1.0, 1.0, 2.0]
    assert spec.controller.base.gains.K == 5.0
    # later overrides beat earlier ones
    assert load_spec({}, ["simulation.seed=1", "simulation.seed=2"]).simulation.seed == 2


def test_override_unknown_key_with_suggestion():
    err = raises(load_spec, {}, ["controller.dtt=0.01"])
    assert err.key == "controller.dtt" and err.location == "--set"
    msg = str(err)
    assert "unknown key 'dtt'" in msg and "did you mean 'dt'" in msg
    assert "valid keys here: dt, damping, damping_options, delay, mode" in msg
    err = raises(load_spec, {}, ["controller.base.gains.Kp=1"])
    assert err.key == "controller.base.gains.Kp" and "did you mean 'K'" in str(err)
    err = raises(load_spec, {}, ["plant.integrater=rk4"])
    assert err.key == "plant.integrater" and "did you mean 'integrator'" in str(err)
    assert "valid keys here: model, backend, dt, integrator, momentum_projection" in str(err)
    err = raises(load_spec, {}, ["simulaton.duration=1"])
    assert "did you mean 'simulation'" in str(err)


def test_override_errors():
    err = raises(load_spec, {}, ["controller.dt"])
    assert "dotted.key=value" in str(err)
    err = raises(load_spec, {}, ["controller..dt=1"])
    assert "dotted.key=value" in str(err)
    err = raises(load_spec, {}, ["controller.dt.x=1"])
    assert "not a mapping" in str(err)
    err = raises(load_spec, {}, ["plant.model.x=1"])
    assert "not a mapping" in str(err)
    err = raises(load_spec, {}, ["controller.dt=[1,"])
    assert err.key == "controller.dt" and "not valid YAML" in str(err)
    err = raises(load_spec, {}, ["extends=x.yaml"])  # overrides come after layering
    assert "unknown key 'extends'" in str(err)


def test_override_value_is_validated_at_set():
    err = raises(load_spec, VALID, ["controller.dt=-0.01"])
    assert err.key == "controller.dt" and err.location == "--set"
    assert str(err).startswith("--set [controller.dt]:")


# --------------------------------------------------------------------------------------------
# Error message shape
# --------------------------------------------------------------------------------------------


def test_wrong_type_names_key_and_line(tmp_path):
    f = write(tmp_path / "m.yaml", "name: m\nsimulation:\n  duration: 10.0\ncontroller:\n  dt: fast\n")
    err = raises(load_spec, f)
    assert err.key == "controller.dt"
    assert err.location == f"{f}:5:7"
    assert str(err) == f"{f}:5:7 [controller.dt]: Input should be a valid number (got 'fast')"


def test_unknown_nested_key(tmp_path):
    f = write(tmp_path / "m.yaml", "controller:\n  base:\n    gains:\n      K: 1.0\n      Kp: 2.0\n")
    err = raises(load_spec, f)
    assert err.key == "controller.base.gains.Kp"
    msg = str(err)
    assert f"{f}:5:7" in msg
    assert "unknown key 'Kp'; valid keys here: K, D (did you mean 'K'?)" in msg


def test_missing_key_points_at_parent(tmp_path):
    f = write(tmp_path / "m.yaml", "metrics:\n  gates:\n    - name: g\n      reduction: max\n")
    err = raises(load_spec, f)
    assert err.key == "metrics.gates[0].signal"
    assert f"{f}:3:7" in str(err) and "required key 'signal' is missing" in str(err)


def test_every_error_is_listed(tmp_path):
    f = write(tmp_path / "m.yaml", (
        "simulation:\n"
        "  seed: true\n"
        "controller:\n"
        "  dt: .nan\n"
        "  v_max: 0\n"
        "  base:\n"
        "    gains:\n"
        "      K: [1.0, 2.0]\n"
        "robot:\n"
        "  initial_arm:\n"
        "    - 0.0\n"
        "    - .inf\n"
        "plant:\n"
        "  integrator: rk45\n"
    ))
    err = raises(load_spec, f)
    msg = str(err)
    assert err.key == "simulation.seed"  # the first error
    assert msg.startswith(f"{f}:2:9 [simulation.seed]: 6 errors in the mission spec:")
    for where, key in [("2:9", "simulation.seed"), ("4:7", "controller.dt"), ("12:7", "robot.initial_arm[1]"),
                       ("8:7", "controller.base.gains.K"), ("5:10", "controller.v_max"),
                       ("14:15", "plant.integrator")]:
        assert f"  - {f}:{where} {key}: " in msg


def test_union_failures_are_one_line():
    err = raises(load_spec_text, "controller:\n  base:\n    gains:\n      K: stiff\n", "s.yaml")
    assert str(err) == ("s.yaml:4:10 [controller.base.gains.K]: Input should be a valid number, "
                        "or a valid list (got 'stiff')")


def test_model_level_error_points_at_its_key(tmp_path):
    # a check across the fields of one section: blamed on the section's key
    f = write(tmp_path / "m.yaml", "name: x\ninspection:\n  camera:\n    near: 2.0\n    far: 1.0\n")
    err = raises(load_spec, f)
    assert err.key == "inspection.camera" and err.location == f"{f}:3:3"
    assert "near (2.0) must be below far (1.0)" in str(err)
    # a check across sections (MissionSpec's own): blamed on the key its message names
    f = write(tmp_path / "n.yaml", "name: x\nsimulation:\n  duration: 1.0\ncontroller:\n  dt: 5.0\n")
    err = raises(load_spec, f)
    assert err.key == "controller.dt" and err.location == f"{f}:5:7"
    assert str(err) == f"{f}:5:7 [controller.dt]: controller.dt (5.0 s) must not exceed simulation.duration (1.0 s)"


def test_yaml_errors(tmp_path):
    err = raises(load_spec_text, "a: 1\nb: [1, 2\nc: 3\n", "s.yaml")
    assert err.location == "s.yaml:3:2" and "invalid YAML" in str(err)
    err = raises(load_spec_text, "controller:\n  dt: 0.01\n  dt: 0.02\n", "s.yaml")
    assert err.key == "controller.dt" and err.location == "s.yaml:3:3" and "s.yaml:2:3" in str(err)
    err = raises(load_spec_text, "controller:\n\tdt: 0.01\n", "s.yaml")
    assert err.location == "s.yaml:2:1" and "tab" in str(err)
    assert raises(load_spec_text, "# nothing\n", "s.yaml").location == "s.yaml:1:1"
    assert "mapping" in str(raises(load_spec_text, "\n- 1\n", "s.yaml"))
    assert raises(load_spec_text, "x: !!python/name:os.system\n", "s.yaml").location == "s.yaml:1:4"
    assert "recursive" in str(raises(load_spec_text, "x: &a [*a]\n", "s.yaml"))
    assert "cannot read" in str(raises(load_spec_text, "name: 2024-13-45\n", "s.yaml"))
    f = tmp_path / "bin.yaml"
    f.write_bytes(b"name: ok\nlabel: \xff\n")
    assert raises(load_spec, f).location == f"{f}:2:8"


def test_dict_source_errors_have_no_line():
    err = raises(load_spec, {"controller": {"dt": "x"}})
    assert err.key == "controller.dt" and err.location is None
    err = raises(load_spec, {"controller": {"dt": 0.03}, "plant": {"dt": 0.007}})
    assert err.key == "plant.dt" and err.location is None


# --------------------------------------------------------------------------------------------
# Deprecated keys (DEPRECATED_KEYS): read with a warning, as if the new key had been written
# --------------------------------------------------------------------------------------------

# (deprecated dotted key, its value as YAML, the new dotted key, the value the spec gets)
ALIASES = [
    ("simulation.dt", "0.01", "controller.dt", 0.01),
    ("simulation.momentum_projection", "false", "plant.momentum_projection", False),
    ("integrator.name", "explicit_euler", "controller.damping", "explicit"),
    ("integrator.name", "imex_euler", "controller.damping", "implicit"),
    ("integrator.name", "implicit_pd", "controller.damping", "implicit_pd"),
    ("integrator.name", "explicit_euler_substeps", "controller.damping", "explicit_substeps"),
    ("integrator.options", "{substeps: 3, rtol: 1.0e-6}", "controller.damping_options", {"substeps": 3, "rtol": 1e-6}),
]
ALIAS_IDS = [f"{old}={raw}" for old, raw, _, _ in ALIASES]


def one_key(dotted: str, raw: str) -> str:
    """YAML text giving the two-level key ``dotted`` the YAML value ``raw``."""
    section, key = dotted.split(".")
    return f"{section}:\n  {key}: {raw}\n"


def deprecation_messages(record) -> list[str]:
    return [str(w.message) for w in record if issubclass(w.category, SpecDeprecationWarning)]


def test_aliases_cover_every_deprecated_key_and_value():
    assert {old for old, _, _, _ in ALIASES} == set(DEPRECATED_KEYS)
    for old, (new, values) in DEPRECATED_KEYS.items():
        (old_section, old_key), (new_section, new_key) = old.split("."), new.split(".")
        field = MissionSpec.model_fields.get(old_section)
        assert field is None or old_key not in field.annotation.model_fields  # gone from the schema
        assert new_key in MissionSpec.model_fields[new_section].annotation.model_fields
        assert set(values or {}) <= {raw for o, raw, _, _ in ALIASES if o == old}  # every old value


def raises_deprecated(fn, *args, **kwargs) -> SpecError:
    """The SpecError of ``fn(...)``, which reads a deprecated key on the way."""
    with pytest.warns(SpecDeprecationWarning):
        return raises(fn, *args, **kwargs)


@pytest.mark.parametrize(("old", "raw", "new", "value"), ALIASES, ids=ALIAS_IDS)
def test_deprecated_key_in_a_file(tmp_path, old, raw, new, value):
    old_file = write(tmp_path / "old.yaml", "name: n\n" + one_key(old, raw))
    new_file = write(tmp_path / "new.yaml", "name: n\n" + one_key(new, json.dumps(value)))
    with pytest.warns(SpecDeprecationWarning) as record:
        spec = load_spec(old_file)
    [msg] = deprecation_messages(record)
    assert msg.startswith(f"{old_file}:3:3: '{old}' is deprecated; write '{new}")
    assert get(spec, new) == value
    assert spec == no_deprecation(load_spec, new_file)
    # the dump is written in the new keys only
    text = dump_spec(spec)
    old_section, old_key = old.split(".")
    assert old_key not in yaml.safe_load(text).get(old_section, {})
    assert no_deprecation(load_spec_text, text) == spec


@pytest.mark.parametrize(("old", "raw", "new", "value"), ALIASES, ids=ALIAS_IDS)
def test_deprecated_key_in_a_child_over_a_parent_in_new_keys(tmp_path, old, raw, new, value):
    write(tmp_path / "parent.yaml", (
        "name: parent\n"
        "controller:\n"
        "  dt: 0.02\n"
        "  damping: implicit_pd\n"
        "  damping_options: {substeps: 2, keep: 1}\n"
        "plant:\n"
        "  momentum_projection: true\n"
    ))
    old_child = write(tmp_path / "old.yaml", "extends: parent.yaml\n" + one_key(old, raw))
    new_child = write(tmp_path / "new.yaml", "extends: parent.yaml\n" + one_key(new, json.dumps(value)))
    with pytest.warns(SpecDeprecationWarning) as record:
        spec = load_spec(old_child)
    [msg] = deprecation_messages(record)
    assert msg.startswith(f"{old_child}:3:3: '{old}' is deprecated")
    assert spec == no_deprecation(load_spec, new_child)
    got = get(spec, new)
    if isinstance(value, dict):  # mappings merge: the parent's other options stay
        assert got == {**{"substeps": 2, "keep": 1}, **value}
    else:
        assert got == value
    assert spec.name == "parent"


def test_deprecated_keys_in_a_parent_under_a_child_in_new_keys(tmp_path):
    write(tmp_path / "parent.yaml", "simulation:\n  dt: 0.01\n  seed: 2\nintegrator:\n  name: explicit_euler\n")
    child = write(tmp_path / "child.yaml", "extends: parent.yaml\ncontroller:\n  dt: 0.02\n")
    with pytest.warns(SpecDeprecationWarning) as record:
        spec = load_spec(child)
    assert len(deprecation_messages(record)) == 2
    assert (spec.controller.dt, spec.controller.damping, spec.simulation.seed) == (0.02, "explicit", 2)


@pytest.mark.parametrize(("old", "raw", "new", "value"), ALIASES, ids=ALIAS_IDS)
def test_deprecated_key_in_an_override(old, raw, new, value):
    with pytest.warns(SpecDeprecationWarning) as record:
        spec = load_spec({}, [f"{old}={raw}"])
    [msg] = deprecation_messages(record)
    assert msg.startswith(f"--set: '{old}' is deprecated; write '{new}")
    assert get(spec, new) == value
    assert spec == no_deprecation(load_spec, {}, [f"{new}={json.dumps(value)}"])


def test_deprecated_override_inside_a_renamed_mapping_and_over_files(tmp_path):
    with pytest.warns(SpecDeprecationWarning, match="write 'controller.damping_options.substeps'"):
        spec = load_spec({}, ["integrator.options.substeps=3"])
    assert spec.controller.damping_options == {"substeps": 3}
    f = write(tmp_path / "m.yaml", "controller:\n  dt: 0.02\n")
    with pytest.warns(SpecDeprecationWarning):
        assert load_spec(f, ["simulation.dt=0.01"]).controller.dt == 0.01  # the override wins
    old = write(tmp_path / "old.yaml", "simulation:\n  dt: 0.02\n")
    with pytest.warns(SpecDeprecationWarning):
        assert load_spec(old, ["controller.dt=0.01"]).controller.dt == 0.01


@pytest.mark.parametrize(("old", "raw", "new", "value"), ALIASES[:3] + ALIASES[-1:],
                         ids=ALIAS_IDS[:3] + ALIAS_IDS[-1:])
def test_old_and_new_key_in_one_document(tmp_path, old, raw, new, value):
    f = write(tmp_path / "m.yaml", "name: n\n" + one_key(old, raw) + one_key(new, json.dumps(value)))
    err = raises(load_spec, f)
    assert err.key == new and err.location == f"{f}:3:3"  # the deprecated key
    assert f"both '{old}' (deprecated) and '{new}' are given; keep only '{new}'" in str(err)
    # whichever of the two comes first
    err = raises(load_spec_text, one_key(new, json.dumps(value)) + one_key(old, raw), "s.yaml")
    assert err.key == new and f"'{old}'" in str(err)


def test_error_on_a_deprecated_key_names_the_new_key_and_the_old_spelling(tmp_path):
    f = write(tmp_path / "m.yaml", "name: x\nsimulation:\n  duration: 10.0\n  dt: -1\n")
    err = raises_deprecated(load_spec, f)
    assert err.key == "controller.dt" and err.location == f"{f}:4:7"  # the old key's value
    assert str(err) == (f"{f}:4:7 [controller.dt]: Input should be greater than 0 "
                        "[written as the deprecated 'simulation.dt'] (got -1)")
    f = write(tmp_path / "n.yaml", "integrator:\n  name: rk4\n")
    err = raises_deprecated(load_spec, f)
    assert err.key == "controller.damping" and err.location == f"{f}:2:9"
    assert "[written as the deprecated 'integrator.name'] (got 'rk4')" in str(err)
    # a key inside a renamed mapping; a union's failures still name the old spelling once
    f = write(tmp_path / "o.yaml", "integrator:\n  options:\n    rtol: [1]\n")
    msg = str(raises_deprecated(load_spec, f))
    assert msg.startswith(f"{f}:3:5 [controller.damping_options.rtol]: Input should be a valid number")
    assert msg.count("[written as the deprecated 'integrator.options.rtol']") == 1
    # one of several errors
    f = write(tmp_path / "p.yaml", "simulation:\n  seed: -1\n  momentum_projection: 3\n")
    msg = str(raises_deprecated(load_spec, f))
    assert (f"  - {f}:3:24 plant.momentum_projection: Input should be a valid boolean "
            "[written as the deprecated 'simulation.momentum_projection'] (got 3)") in msg


def test_error_on_a_deprecated_key_from_a_child_or_an_override(tmp_path):
    write(tmp_path / "parent.yaml", "controller:\n  dt: 0.02\n")
    child = write(tmp_path / "child.yaml", "extends: parent.yaml\nsimulation:\n  dt: fast\n")
    err = raises_deprecated(load_spec, child)
    assert err.key == "controller.dt" and err.location == f"{child}:3:7"
    assert "[written as the deprecated 'simulation.dt']" in str(err)
    err = raises_deprecated(load_spec, {}, ["simulation.dt=-1"])
    assert str(err) == ("--set [controller.dt]: Input should be greater than 0 "
                        "[written as the deprecated 'simulation.dt'] (got -1)")
    # the new key set over a file in the old keys: the value is the override's, so is the blame
    old = write(tmp_path / "old.yaml", "simulation:\n  dt: 0.01\n")
    err = raises_deprecated(load_spec, old, ["controller.dt=-1"])
    assert err.location == "--set" and "deprecated" not in str(err)
    # and a cross-section check on a deprecated key
    f = write(tmp_path / "m.yaml", "simulation:\n  duration: 1.0\n  dt: 5.0\n")
    err = raises_deprecated(load_spec, f)
    assert err.key == "controller.dt" and err.location == f"{f}:3:7"
    assert "must not exceed simulation.duration (1.0 s) [written as the deprecated 'simulation.dt']" in str(err)


# --------------------------------------------------------------------------------------------
# Checks across sections (MissionSpec._periods)
# --------------------------------------------------------------------------------------------

# (YAML, key blamed, line:col of its value, part of the message)
CROSS = {
    "plant_dt_not_dividing": ("controller:\n  dt: 0.03\nplant:\n  dt: 0.007\n", "plant.dt", "4:7",
                              "plant.dt (0.007 s) must divide controller.dt (0.03 s) a whole number of times"),
    "plant_dt_above_control_period": ("plant:\n  dt: 0.06\n", "plant.dt", "2:7",
                                      "plant.dt (0.06 s) must divide controller.dt (0.03 s)"),
    "reduced_plant_dt": ("plant:\n  model: reduced\n  dt: 0.01\n", "plant.dt", "3:7",
                         "the reduced plant steps at the control period controller.dt (0.03 s); leave plant.dt null"),
    "reduced_plant_integrator": ("plant:\n  model: reduced\n  integrator: rk4\n", "plant.integrator", "3:15",
                                 "the reduced plant has no integrator of its own"),
    "reduced_plant_delay": ("plant:\n  model: reduced\ncontroller:\n  delay: 1\n", "controller.delay", "4:10",
                            "no held command to delay; use plant.model: multibody"),
    "reduced_plant_backend": ("plant:\n  model: reduced\n  backend: mujoco\n", "plant.backend", "3:12",
                              "the reduced plant has no backend"),
    "implicitfast_pinocchio": ("plant:\n  integrator: implicitfast\n", "plant.integrator", "2:15",
                               "'implicitfast' is MuJoCo's; the pinocchio backend has rk4 and euler"),
    "dt_exceeds_duration": ("simulation:\n  duration: 1.0\ncontroller:\n  dt: 2.0\n", "controller.dt", "4:7",
                            "controller.dt (2.0 s) must not exceed simulation.duration (1.0 s)"),
    # only the duration is given: it is the key to blame
    "duration_below_default_dt": ("simulation:\n  duration: 0.01\n", "simulation.duration", "2:13",
                                  "controller.dt (0.03 s) must not exceed simulation.duration (0.01 s)"),
}


@pytest.mark.parametrize("case", CROSS)
def test_cross_section_check(case):
    text, key, where, fragment = CROSS[case]
    err = no_deprecation(raises, load_spec_text, text, "s.yaml")
    assert err.key == key and err.location == f"s.yaml:{where}"
    assert str(err).startswith(f"s.yaml:{where} [{key}]: ")
    assert fragment in str(err)


def test_cross_section_check_from_an_override():
    err = raises(load_spec, {}, ["plant.dt=0.007"])
    assert str(err).startswith("--set [plant.dt]: plant.dt (0.007 s) must divide controller.dt")
    err = raises(load_spec, {"plant": {"model": "reduced"}}, ["controller.delay=1"])
    assert err.key == "controller.delay" and err.location == "--set"


@pytest.mark.parametrize("text", [
    "controller:\n  dt: 0.03\nplant:\n  dt: 0.01\n",  # 3 plant steps per control period
    "controller:\n  dt: 0.03\nplant:\n  dt: 0.03\n",
    "controller:\n  dt: 0.1\nplant:\n  dt: 0.001\n",
    "plant:\n  model: reduced\n  dt: 0.03\n",  # the reduced plant at the control period, spelt out
    "plant:\n  model: reduced\ncontroller:\n  delay: 0\n",
    "plant:\n  backend: mujoco\n  integrator: implicitfast\n",
    "plant:\n  integrator: euler\ncontroller:\n  delay: 1\n",
    "simulation:\n  duration: 1.0\ncontroller:\n  dt: 1.0\n",
], ids=["divides", "equal", "hundred", "reduced_dt_equal", "reduced_no_delay", "mujoco_implicitfast",
        "pinocchio_euler_delay", "dt_equals_duration"])
def test_cross_section_checks_pass(text):
    no_deprecation(load_spec_text, text)


# --------------------------------------------------------------------------------------------
# Bad-input corpus (R9 of docs/reliability.md)
# --------------------------------------------------------------------------------------------


def _header(path: Path) -> tuple[str, int | None]:
    lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    m = re.fullmatch(r"# expect: (.+?)\s*", lines[0]) if lines else None
    assert m, f"{path.name}: first line must be '# expect: <dotted.key or regex>'"
    line = re.fullmatch(r"# line: (\d+)\s*", lines[1]) if len(lines) > 1 else None
    return m.group(1), int(line.group(1)) if line else None


def test_corpus_size():
    assert len(BAD) >= 30
    for path in BAD:
        _header(path)


@pytest.mark.parametrize("path", BAD, ids=[p.stem for p in BAD])
def test_corpus_case(path):
    expect, line = _header(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        err = raises(load_spec, path)
    used_old_keys = [str(w.message) for w in caught if issubclass(w.category, SpecDeprecationWarning)]
    if not path.stem.startswith("deprecated_"):  # only those are written in the old keys
        assert used_old_keys == [], used_old_keys
    msg = str(err)
    assert expect in msg or re.search(expect, msg, re.DOTALL), f"{msg!r} does not mention {expect!r}"
    assert re.search(r"\.yaml:\d+:\d+", msg), msg
    if line is not None:
        assert f"{path}:{line}:" in msg, f"expected {path.name}:{line}: in {msg!r}"


def test_corpus_positive_control():
    spec = no_deprecation(load_spec, VALID)
    assert spec != MissionSpec()
    assert spec.name == "corpus-valid"
    assert (spec.controller.dt, spec.controller.damping, spec.plant.dt) == (0.01, "explicit_substeps", 0.005)
    assert load_spec_text(dump_spec(spec)) == spec


def test_relative_mesh_and_robot_paths_resolve_against_the_spec_file(tmp_path, monkeypatch):
    from breve.model import ROBOTS_DIR

    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "arm.urdf").write_text((ROBOTS_DIR / "ur3_box.urdf").read_text())
    (tmp_path / "models" / "sat.stl").write_bytes(b"solid x\nendsolid x\n")
    spec_file = tmp_path / "mission.yaml"
    spec_file.write_text("robot: {model: models/arm.urdf}\ntarget: {mesh: models/sat.stl}\n")
    monkeypatch.chdir("/")
    spec = load_spec(spec_file)
    assert spec.robot.model == str((tmp_path / "models" / "arm.urdf").resolve())
    assert spec.target.mesh == str((tmp_path / "models" / "sat.stl").resolve())
    # Shipped names and paths that are not next to the spec stay as written.
    other = tmp_path / "other.yaml"
    other.write_text("robot: {model: ur3_box}\ntarget: {mesh: elsewhere/sat.stl}\n")
    spec = load_spec(other)
    assert spec.robot.model == "ur3_box" and spec.target.mesh == "elsewhere/sat.stl"
