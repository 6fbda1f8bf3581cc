"""Mission-spec loading: round trip, layering, overrides, error messages, bad-input corpus (R9)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from breve.errors import SpecError
from breve.spec import MissionSpec, dump_spec, load_spec, load_spec_text, spec_hash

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


# A spec with every leaf different from its default (checked by test_non_default_fixture).
NON_DEFAULT = {
    "name": "everything-changed",
    "simulation": {"dt": 0.005, "duration": 42.5, "termination": "duration", "seed": 123,
                   "momentum_projection": False},
    "robot": {"model": "ur5_box", "bus_frame": "base_link", "ee_frame": "tool0", "camera_frame": "cam",
              "initial_arm": [0.5, -1.0, 1.0, -0.5, 0.25, 1e-3]},
    "target": {"mesh": "meshes/asteroid.obj", "radius": 2.5, "recentre": True},
    "inspection": {"enabled": False, "mark_every": 3,
                   "camera": {"h_fov_deg": 40.0, "v_fov_deg": 30.0, "n_rays_h": 32, "n_rays_v": 24,
                              "near": 0.1, "far": 2.0}},
    "uncertainty": {"enabled": True, "camera_position_std": 0.01, "camera_angle_std": 0.002,
                    "state_position_std": 0.003, "state_velocity_std": 0.001, "force_std": 0.05},
    "guidance": {
        "orbit": {"clearance": 0.5, "revolutions": 2.5, "tilt": -0.3, "cruise_speed": 0.2},
        "startup": {"ramp_time": 0.0},
        "lookahead": 0.75,
        "camera": {"standoff": 0.4},
    },
    "controller": {
        "mode": "com",
        "com": {"K": 0.0, "D": 3.5, "F_max": 0.75},
        "base": {"gains": {"K": [1.0, 2.0, 3.0], "D": 0.0}, "derate": {"gain": True}, "torque_limit": 0.02},
        "ee": {
            "gains": {"K_pos": 5.0, "K_rot": [0.5, 0.5, 2.0], "D_pos": [1.0, 2.0, 3.0], "D_rot": 0.05},
            "integral": {"enabled": True, "K_i": 1.25, "limit": 0.5},
        },
        "conditioning": {"low": 0.0, "high": 1e-3, "floor": 1.0},
        "reconstruction": {"onset": 0.1, "lambda_max": 0.0},
        "v_max": 1.5,
        "joint_limit_clip": False,
    },
    "integrator": {"name": "rk4", "options": {"rtol": 1e-9, "max_iter": 10, "scheme": "yes", "adaptive": True}},
    "logging": {"segment_steps": 1, "out_dir": "/tmp/runs with spaces"},
    "metrics": {
        "window_start": 0.0,
        "gates": [
            {"name": "g1", "signal": "pe_err", "reduction": "rms", "threshold": 0.5, "op": ">=", "limit": -1.0,
             "unit": "m", "label": "a: label with 'quotes' and # hash"},
            {"name": "g2", "signal": "on", "reduction": "frac_above", "threshold": 2.0},
        ],
    },
}


def leaves(value, prefix=""):
    """(dotted path, value) of every leaf; free-form mappings (integrator.options) are leaves."""
    if isinstance(value, dict) and prefix != "integrator.options":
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
    assert same == []


def test_non_default_round_trip():
    spec = load_spec(NON_DEFAULT)
    text = dump_spec(spec)
    back = load_spec_text(text)
    assert back == spec
    # types survive too (int stays int in the options union, list stays list)
    assert back.integrator.options == {"rtol": 1e-9, "max_iter": 10, "scheme": "yes", "adaptive": True}
    assert type(back.integrator.options["max_iter"]) is int
    assert back.controller.base.gains.K == [1.0, 2.0, 3.0]
    assert dump_spec(back) == text


def test_dump_is_block_style_in_schema_order():
    text = dump_spec(load_spec(NON_DEFAULT))
    assert "{" not in text and "[" not in text
    top = [line.split(":")[0] for line in text.splitlines() if line and not line.startswith(" ")]
    assert top == list(MissionSpec.model_fields)
    sim = yaml.safe_load(text)["simulation"]
    assert list(sim) == ["dt", "duration", "termination", "seed", "momentum_projection"]


def test_spec_hash():
    a, b = MissionSpec(), load_spec_text(dump_spec(MissionSpec()))
    h = spec_hash(a)
    assert re.fullmatch(r"[0-9a-f]{64}", h)
    assert spec_hash(b) == h
    assert spec_hash(load_spec({}, ["simulation.seed=1"])) != h
    # independent of the order the keys were written in
    x = load_spec({"simulation": {"seed": 3, "dt": 0.01}, "name": "n"})
    y = load_spec({"name": "n", "simulation": {"dt": 0.01, "seed": 3}})
    assert spec_hash(x) == spec_hash(y)


# --------------------------------------------------------------------------------------------
# Sources
# --------------------------------------------------------------------------------------------


def test_sources(tmp_path):
    f = write(tmp_path / "m.yaml", "simulation:\n  dt: 0.02\n")
    assert load_spec(f).simulation.dt == 0.02
    assert load_spec(str(f)).simulation.dt == 0.02
    assert load_spec_text(f.read_text()).simulation.dt == 0.02
    spec = load_spec({"simulation": {"dt": 0.02}})
    assert load_spec(spec) is spec
    changed = load_spec(spec, ["simulation.seed=5"])
    assert (changed.simulation.dt, changed.simulation.seed) == (0.02, 5)


def test_str_is_a_path_not_yaml():
    err = raises(load_spec, "simulation:\n  dt: 0.02\n")
    assert "load_spec_text" in str(err)
    err = raises(load_spec, "no/such/file.yaml")
    assert "not found" in str(err)


def test_exponent_floats_without_a_dot():
    # PyYAML's YAML 1.1 reads these as strings; the spec loader reads them as floats
    spec = load_spec_text("simulation:\n  dt: 1e-3\n  duration: 2E+2\n")
    assert (spec.simulation.dt, spec.simulation.duration) == (1e-3, 200.0)
    assert load_spec_text("name: '1e-3'\n").name == "1e-3"
    assert load_spec_text(dump_spec(load_spec({"name": "1e-3"}))).name == "1e-3"


def test_merge_keys(tmp_path):
    text = "simulation:\n  <<: {dt: 0.5, duration: 10.0}\n  dt: 0.25\n"
    spec = load_spec_text(text)
    assert (spec.simulation.dt, spec.simulation.duration) == (0.25, 10.0)


# --------------------------------------------------------------------------------------------
# Layering
# --------------------------------------------------------------------------------------------


@pytest.fixture
def layered(tmp_path):
    write(tmp_path / "base.yaml", (
        "name: base\n"
        "simulation:\n"
        "  dt: 0.01\n"
        "  duration: 100.0\n"
        "controller:\n"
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
        "simulation:\n"
        "  dt: 0.02\n"
    ))
    return tmp_path


def test_child_overrides_parent(layered):
    spec = load_spec(layered / "mid.yaml")
    assert spec.name == "base"
    assert (spec.simulation.dt, spec.simulation.duration, spec.simulation.seed) == (0.01, 100.0, 4)
    # mappings merge recursively: D kept from the parent, K replaced
    assert (spec.controller.base.gains.K, spec.controller.base.gains.D) == (5.0, 1.0)


def test_lists_replace(layered):
    spec = load_spec(layered / "mid.yaml")
    assert [g.name for g in spec.metrics.gates] == ["c"]


def test_chained_extends(layered):
    spec = load_spec(layered / "sub" / "child.yaml")  # paths are relative to each file
    assert spec.name == "child"
    assert (spec.simulation.dt, spec.simulation.duration, spec.simulation.seed) == (0.02, 100.0, 4)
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
    child = write(tmp_path / "child.yaml", "extends: parent.yaml\n\n\nsimulation:\n  dt: fast\n")
    msg = str(raises(load_spec, child))
    assert f"{tmp_path / 'parent.yaml'}:3:13 simulation.duration" in msg
    assert f"{tmp_path / 'child.yaml'}:5:7 simulation.dt" in msg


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
    spec = load_spec({}, [
        "simulation.dt=0.01",
        "simulation.seed=3",
        "controller.joint_limit_clip=false",
        "controller.base.derate.gain=true",
        "controller.base.gains.K=[1,2,3]",
        "integrator.name=explicit_euler",
        "integrator.options.rtol=1e-6",
        "robot.initial_arm=[0, 0, 0, 0, 0, 0]",
        "robot.bus_frame=bus",
        "robot.bus_frame=null",
        "name=a=b",
    ])
    assert spec.simulation.dt == 0.01 and spec.simulation.seed == 3
    assert spec.controller.joint_limit_clip is False and spec.controller.base.derate.gain is True
    assert spec.controller.base.gains.K == [1.0, 2.0, 3.0]
    assert spec.integrator.name == "explicit_euler"  # names are checked by the registry, not here
    assert spec.integrator.options == {"rtol": 1e-6}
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
    spec = load_spec(layered / "sub" / "child.yaml", ["simulation.dt=0.05", "controller.base.gains.D=[1, 1, 2]"])
    assert spec.simulation.dt == 0.05
    assert spec.controller.base.gains.D == [1.0, 1.0, 2.0]
    assert spec.controller.base.gains.K == 5.0
    # later overrides beat earlier ones
    assert load_spec({}, ["simulation.seed=1", "simulation.seed=2"]).simulation.seed == 2


def test_override_unknown_key_with_suggestion():
    err = raises(load_spec, {}, ["simulation.dtt=0.01"])
    assert err.key == "simulation.dtt" and err.location == "--set"
    msg = str(err)
    assert "unknown key 'dtt'" in msg and "did you mean 'dt'" in msg
    assert "valid keys here: dt, duration, termination, seed" in msg
    err = raises(load_spec, {}, ["controller.base.gains.Kp=1"])
    assert err.key == "controller.base.gains.Kp" and "did you mean 'K'" in str(err)
    err = raises(load_spec, {}, ["simulaton.dt=1"])
    assert "did you mean 'simulation'" in str(err)


def test_override_errors():
    err = raises(load_spec, {}, ["simulation.dt"])
    assert "dotted.key=value" in str(err)
    err = raises(load_spec, {}, ["simulation..dt=1"])
    assert "dotted.key=value" in str(err)
    err = raises(load_spec, {}, ["simulation.dt.x=1"])
    assert "not a mapping" in str(err)
    err = raises(load_spec, {}, ["simulation.dt=[1,"])
    assert err.key == "simulation.dt" and "not valid YAML" in str(err)
    err = raises(load_spec, {}, ["extends=x.yaml"])  # overrides come after layering
    assert "unknown key 'extends'" in str(err)


def test_override_value_is_validated_at_set():
    err = raises(load_spec, VALID, ["simulation.dt=-0.01"])
    assert err.key == "simulation.dt" and err.location == "--set"
    assert str(err).startswith("--set [simulation.dt]:")


# --------------------------------------------------------------------------------------------
# Error message shape
# --------------------------------------------------------------------------------------------


def test_wrong_type_names_key_and_line(tmp_path):
    f = write(tmp_path / "m.yaml", "name: m\nsimulation:\n  duration: 10.0\n  dt: fast\n")
    err = raises(load_spec, f)
    assert err.key == "simulation.dt"
    assert err.location == f"{f}:4:7"
    assert str(err) == f"{f}:4:7 [simulation.dt]: Input should be a valid number (got 'fast')"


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
        "  dt: .nan\n"
        "  seed: true\n"
        "controller:\n"
        "  v_max: 0\n"
        "  base:\n"
        "    gains:\n"
        "      K: [1.0, 2.0]\n"
        "robot:\n"
        "  initial_arm:\n"
        "    - 0.0\n"
        "    - .inf\n"
    ))
    err = raises(load_spec, f)
    msg = str(err)
    assert err.key == "simulation.dt"  # the first error
    assert msg.startswith(f"{f}:2:7 [simulation.dt]: 5 errors in the mission spec:")
    for where, key in [("2:7", "simulation.dt"), ("3:9", "simulation.seed"), ("12:7", "robot.initial_arm[1]"),
                       ("8:7", "controller.base.gains.K"), ("5:10", "controller.v_max")]:
        assert f"  - {f}:{where} {key}: " in msg


def test_union_failures_are_one_line():
    err = raises(load_spec_text, "controller:\n  base:\n    gains:\n      K: stiff\n", "s.yaml")
    assert str(err) == ("s.yaml:4:10 [controller.base.gains.K]: Input should be a valid number, "
                        "or a valid list (got 'stiff')")


def test_model_level_error_points_at_its_key(tmp_path):
    f = write(tmp_path / "m.yaml", "name: x\nsimulation:\n  dt: 5.0\n  duration: 1.0\n")
    err = raises(load_spec, f)
    assert err.key == "simulation" and err.location == f"{f}:2:1"
    assert "must not exceed duration" in str(err)


def test_yaml_errors(tmp_path):
    err = raises(load_spec_text, "a: 1\nb: [1, 2\nc: 3\n", "s.yaml")
    assert err.location == "s.yaml:3:2" and "invalid YAML" in str(err)
    err = raises(load_spec_text, "simulation:\n  dt: 0.01\n  dt: 0.02\n", "s.yaml")
    assert err.key == "simulation.dt" and err.location == "s.yaml:3:3" and "s.yaml:2:3" in str(err)
    err = raises(load_spec_text, "simulation:\n\tdt: 0.01\n", "s.yaml")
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
    err = raises(load_spec, {"simulation": {"dt": "x"}})
    assert err.key == "simulation.dt" and err.location is None


# --------------------------------------------------------------------------------------------
# Bad-input corpus (RELIABILITY.md R9)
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
    err = raises(load_spec, path)
    msg = str(err)
    assert expect in msg or re.search(expect, msg, re.DOTALL), f"{msg!r} does not mention {expect!r}"
    assert re.search(r"\.yaml:\d+:\d+", msg), msg
    if line is not None:
        assert f"{path}:{line}:" in msg, f"expected {path.name}:{line}: in {msg!r}"


def test_corpus_positive_control():
    spec = load_spec(VALID)
    assert spec != MissionSpec()
    assert spec.name == "corpus-valid"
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
