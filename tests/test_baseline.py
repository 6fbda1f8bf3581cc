"""Baselines: pin a run's array hashes (and arrays), check runs against them signal by signal."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import breve
from breve.campaign import BaselineError, check_baseline, pin_baseline
from breve.campaign.commands import baseline_check_command, baseline_pin_command
from breve.runlog import open_run

SPEC = Path(__file__).resolve().parents[1] / "specs" / "inspection_ideal.yaml"
SHORT = ["simulation.duration=8", "simulation.termination=duration", "metrics.window_start=2",
         "controller.gains=spec"]  # the diagonal gains: a changed gain key changes the flight


@pytest.fixture(scope="module")
def pinned(tmp_path_factory):
    """A short reference run pinned as baseline 'ref' in a fresh store."""
    base = tmp_path_factory.mktemp("baseline")
    run = breve.run(SPEC, out=base / "run", overrides=SHORT)
    path = pin_baseline(run.run_dir, "ref", store=base / "store")
    return {"run": run.run_dir, "store": base / "store", "path": path, "base": base}


def test_pin_records_hashes_shapes_spec_and_provenance(pinned):
    doc = json.loads(pinned["path"].read_text())
    reader = open_run(pinned["run"])
    assert doc["name"] == "ref" and doc["run"]["n_steps"] == reader.n_steps == 266
    assert {n: s["sha256"] for n, s in doc["signals"].items()} == reader.array_hashes()
    assert doc["signals"]["q"]["shape"] == [reader.schema["q"].shape[0]] and doc["signals"]["t"]["shape"] == []
    assert doc["run"]["spec_sha256"] == reader.manifest["spec_sha256"] and doc["spec"] == reader.spec
    assert doc["provenance"]["numpy"] == np.__version__ and doc["run"]["provenance"]["pyarrow"]
    with np.load(pinned["store"] / "ref.npz", allow_pickle=False) as npz:
        np.testing.assert_array_equal(npz["v_breve"], reader.signal("v_breve"))
    with pytest.raises(BaselineError, match="force"):
        pin_baseline(pinned["run"], "ref", store=pinned["store"])
    with pytest.raises(BaselineError, match="file name"):
        pin_baseline(pinned["run"], "../escape", store=pinned["store"])


def test_same_run_and_a_rerun_of_the_pinned_spec_are_identical(pinned):
    same = check_baseline("ref", pinned["run"], store=pinned["store"])
    assert same.identical and not (same.changed or same.missing or same.added)
    assert same.render().startswith("baseline 'ref': IDENTICAL")
    # Re-runs the archived spec (R11 of docs/reliability.md).
    rerun = check_baseline("ref", store=pinned["store"])
    assert rerun.identical and rerun.rerun and rerun.spec_sha256_run == rerun.spec_sha256_pinned


def test_a_changed_gain_names_the_changed_signals(pinned):
    """Bus stiffness K 2 -> 3: the bus rate and everything downstream change; time does not."""
    changed = breve.run(SPEC, out=pinned["base"] / "K3", overrides=[*SHORT, "controller.base.gains.K=3.0"])
    diff = check_baseline("ref", changed.run_dir, store=pinned["store"])
    assert not diff.identical and not diff.missing and not diff.added
    for name in ("omega_b", "v_breve", "q", "F_breve", "tau_held"):
        assert name in diff.changed, name
        entry = diff.signal(name)
        assert entry.max_abs > 0 and entry.max_rel > 0 and entry.first_step is not None, entry
    assert diff.signal("t").status == "identical"
    assert diff.spec_sha256_pinned != diff.spec_sha256_run
    text = diff.render()
    assert text.startswith("baseline 'ref': DIFFERS") and "spec sha256: differs" in text
    assert "omega_b" in text and "max abs diff" in text and "changed" in text
    assert "\n t " not in text, "identical signals are counted, not listed"
    # As the command: exit 1 when it differs, 0 when identical.
    assert baseline_check_command("ref", str(changed.run_dir), str(pinned["store"])) == 1
    assert baseline_check_command("ref", str(pinned["run"]), str(pinned["store"])) == 0


def test_missing_and_added_signals_and_lengths(pinned, tmp_path):
    """A run with one signal fewer and one more, and a different length, reads as such."""
    from breve.runlog import RunWriter

    reader = open_run(pinned["run"])
    names = [n for n in reader.signals() if n != "pe_err"]
    with RunWriter(tmp_path / "edited", reader.spec, {"spec_sha256": "x"}) as w:
        for k in range(100):
            w.append({**{n: reader.signal(n)[k] for n in names}, "extra": float(k)})
    diff = check_baseline("ref", tmp_path / "edited", store=pinned["store"])
    assert diff.missing == ["pe_err"] and diff.added == ["extra"] and not diff.identical
    assert diff.signal("t").status == "changed" and diff.signal("t").max_abs == 0
    assert "steps 266 -> 100" in diff.signal("t").note
    assert "steps: pinned 266, run 100" in diff.render()


def test_pin_command(pinned, capsys):
    assert baseline_pin_command(str(pinned["run"]), "ref2", str(pinned["store"])) == 0
    assert "pinned baseline 'ref2'" in capsys.readouterr().out
    with pytest.raises(BaselineError, match="no baseline 'nope'"):
        check_baseline("nope", pinned["run"], store=pinned["store"])
