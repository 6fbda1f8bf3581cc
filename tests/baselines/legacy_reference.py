"""The legacy spec's pinned reference (``legacy_explicit_20s.json``): what a test compares, and how
it is pinned again.

The legacy spec (``specs/legacy_explicit.yaml``, 20 s, 666 steps) flies the seed's explicit law
past its limit: a growing period-2 held by the wheel torque limit. Such a run amplifies a
difference in the last bit by about 1.3 per period (measured between two SIMD settings of one
machine: 1e-15 at step 20, 1e-12 at step 92, 1e-3 at step 172), so it is compared in two ways:

- **across machines**: the first :data:`SMOOTH_STEPS` steps of q, v and omega_b to
  :data:`SMOOTH_ATOL`, before the amplification reaches it, and the statistics that matter over
  the whole run (the dominant lag-1 of omega_b over 10-20 s, p99 and max of |omega_b|, peak
  dt mu_max, the wheels' saturated fraction, the final coverage) to tolerances set from the same
  measurement;
- **bit for bit**, on the machine whose fingerprint and numerical packages pinned the hashes
  (``breve.runlog.provenance.machine_fingerprint``); elsewhere the test says what differs.

Re-pin on a new lock or machine: ``.venv/bin/python tests/baselines/legacy_reference.py``
(it adds this machine's hashes to the file, and with ``--reference`` also replaces the compared
arrays and statistics).
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
BASELINE = HERE / "legacy_explicit_20s.json"
SPEC = HERE.parents[1] / "specs" / "legacy_explicit.yaml"
OVERRIDES = ["simulation.duration=20", "simulation.termination=duration"]

#: Steps compared across machines (1.8 s): two SIMD settings of one machine differ there by at most
#: 1.3e-15 in q and 5.0e-15 in v (7e-13 by step 90, 1e-9 by step 118).
SMOOTH_STEPS = 60
#: Tolerance on q [m, quaternion, rad] and v [m/s, rad/s] over those steps: 200x the measured 5e-15.
SMOOTH_ATOL = 1e-12
#: Signals whose sha256 is pinned per machine fingerprint.
HASHED = ("q", "v", "omega_b", "coverage")
#: Packages whose version changes this run's numbers (a hash pinned under other versions is not
#: expected to hold).
NUMERIC_PACKAGES = ("numpy", "scipy", "pin", "coal", "numba", "llvmlite", "trimesh", "embreex")


def signal_hashes(reader) -> dict[str, str]:
    return {name: hashlib.sha256(np.ascontiguousarray(reader.signal(name)).tobytes()).hexdigest()
            for name in HASHED}


def statistics(reader) -> dict[str, float]:
    """The run's statistics compared across machines (see the module docstring)."""
    from breve.diagnostics import direction_evidence

    t = reader.signal("t")
    omega_b = reader.signal("omega_b")
    rate = np.linalg.norm(omega_b, axis=1)
    return {
        "omega_b_lag1_10_20s": direction_evidence(omega_b[t >= 10.0]).dominant_lag1,
        "omega_b_norm_p99": float(np.percentile(rate, 99)),
        "omega_b_norm_max": float(rate.max()),
        "dt_mu_max_peak": float(reader.signal("dt_mu_max").max()),
        "wheel_saturated_fraction": float(reader.signal("bus_torque_saturated").any(axis=1).mean()),
        "coverage_final": float(reader.signal("coverage")[-1]),
    }


#: Absolute tolerance of each statistic across machines, with the difference measured between two
#: SIMD settings of one machine (AVX2 + FMA kernels against SSE4.2 ones, OpenBLAS Haswell against
#: Sandybridge, Numba for znver3 against sandybridge) when it was set.
STATISTIC_ATOL = {
    "omega_b_lag1_10_20s": 0.05,        # measured 0.0084 (-0.4764 vs -0.4679)
    "omega_b_norm_p99": 0.003,          # measured 8.2e-4 (0.0915 vs 0.0907 rad/s)
    "omega_b_norm_max": 0.001,          # measured 4.2e-5
    "dt_mu_max_peak": 1e-9,             # measured 9e-16: set by the smooth first steps
    "wheel_saturated_fraction": 0.05,   # measured 0.009 (0.698 vs 0.707)
    "coverage_final": 0.005,            # measured 0.0
}


def fly(out: Path):
    import breve
    from breve.runlog import open_run

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the StabilityWarning the legacy spec exists to raise
        res = breve.run(SPEC, out=out, overrides=OVERRIDES)
    return open_run(res.run_dir)


def load() -> dict:
    return json.loads(BASELINE.read_text())


def main(argv: list[str]) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        reader = fly(Path(tmp) / "legacy")
        prov = reader.manifest["provenance"]
        doc = load() if BASELINE.exists() else {"pinned": []}
        entry = {"fingerprint": prov["machine"],
                 "packages": {k: prov["packages"].get(k) for k in NUMERIC_PACKAGES},
                 "hashes": signal_hashes(reader)}
        doc["pinned"] = [e for e in doc["pinned"] if (e["fingerprint"], e["packages"]) !=
                         (entry["fingerprint"], entry["packages"])] + [entry]
        if "--reference" in argv or "reference" not in doc:
            doc["reference"] = {
                "steps": SMOOTH_STEPS,
                **{name: reader.signal(name)[:SMOOTH_STEPS].tolist() for name in ("q", "v", "omega_b")},
                "statistics": statistics(reader),
                "pinned_on": entry["fingerprint"],
            }
    BASELINE.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"pinned {entry['hashes']} for {entry['fingerprint']['numpy_simd']} {entry['fingerprint']['blas']}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
