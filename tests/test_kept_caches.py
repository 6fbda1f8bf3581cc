"""The per-process caches a campaign worker's cases share (breve._kept): a case that reads the
kept values logs, bit for bit, what it logs when it makes them, and a changed input is not served
another's value."""

from __future__ import annotations

import json

import numpy as np
import trimesh
from conftest import SPECS

import breve
from breve.diagnostics import start_record
from breve.guidance import mission as guidance_mission
from breve.hardware import layout
from breve.inspection import keepout, targets
from breve.runlog import open_run
from breve.sim import preflight

CACHES = [(targets, "_TARGETS"), (layout, "_SPANNING"), (start_record, "_RECORDS"), (guidance_mission, "_PATHS"),
          (keepout, "_BVHS"), (keepout, "_BODIES"), (preflight, "_PATH_LEAST"), (preflight, "_START_NEAREST")]


def _empty_caches() -> None:
    for module, name in CACHES:
        cache = getattr(module, name)
        setattr(module, name, type(cache)(cache.size))


def _flown(out, overrides) -> tuple[dict, dict]:
    breve.run(SPECS / "inspection.yaml", out=out, overrides=["simulation.duration=1"] + overrides)
    summary = json.loads((out / "summary.json").read_text())
    manifest = json.loads((out / "manifest.json").read_text())
    return open_run(out).array_hashes(), {"period_map": summary["period_map"], "target": manifest["target"],
                                          "scorecard": summary["scorecard"]}


def test_a_case_on_the_kept_values_logs_what_it_logs_on_made_ones(tmp_path):
    """The reference mission after emptied caches (every value made), then another mission that
    fills them with its own (another seed and CoM rate), then the first again (every value
    kept): the same sha256 for each of its signals (over 50), the same period-map record, target
    record and scorecard."""
    _empty_caches()
    made = _flown(tmp_path / "made", [])
    assert all(len(getattr(m, n)) == 1 for m, n in CACHES), [(n, len(getattr(m, n))) for m, n in CACHES]
    _flown(tmp_path / "other", ["simulation.seed=7", "controller.rates.com=0.6"])
    kept = _flown(tmp_path / "kept", [])
    assert len(made[0]) > 50 and made[0] == kept[0]
    assert made[1] == kept[1]


def test_a_mesh_file_that_changes_is_read_again(tmp_path):
    """The target cache is keyed by the file's bytes: the same path with other contents is a new
    target (its bounding radius the new box's), and the same contents under the same path the kept one."""
    path = tmp_path / "box.stl"
    trimesh.creation.box(extents=(1.0, 1.0, 1.0)).export(path)
    spec = type("T", (), {"mesh": str(path), "recentre": False, "scale": None, "size": None, "units": "m"})()
    first = targets.load_target(spec)
    assert targets.load_target(spec) is first
    trimesh.creation.box(extents=(2.0, 1.0, 1.0)).export(path)
    second = targets.load_target(spec)
    assert second is not first
    np.testing.assert_allclose(second.bounding_radius, np.linalg.norm([1.0, 0.5, 0.5]), rtol=1e-12)


def test_the_kept_start_distance_is_each_starts_own(capsys):
    """The start's nearest body is kept by (robot, start, target): a start 1 mm nearer the sphere
    is not served the kept one (0.3 m from keep_out.distance's 0.3 at clearance 0.615 on a sphere:
    one passes, the other is refused, in either order and again after both are kept)."""
    from breve.cli import main

    _empty_caches()
    for clearance, code in [("0.615", 0), ("0.614", 2), ("0.615", 0), ("0.614", 2)]:
        assert main(["check", str(SPECS / "inspection_ideal.yaml"), "-q", "--set", "target.mesh=sphere",
                     "--set", f"guidance.orbit.clearance={clearance}"]) == code, clearance
        err = capsys.readouterr().err
        assert ("0.299 m from the target's surface" in err) == (code == 2), err
    assert len(preflight._START_NEAREST) == 2


def test_a_meshs_fingerprint_follows_an_edit_of_its_arrays():
    """MeshTarget.fingerprint keeps its sha256 while trimesh's tracked arrays are unwritten: an
    edit in place (a vertex moved 1 um, then back) is a new fingerprint, then the first again."""
    box = targets.MeshTarget(trimesh.creation.box(extents=(1.0, 1.0, 1.0)))
    first = box.fingerprint()
    assert box.fingerprint() == first
    box.mesh.vertices[0, 0] += 1e-6
    moved = box.fingerprint()
    box.mesh.vertices[0, 0] -= 1e-6
    assert moved != first and box.fingerprint() == first
