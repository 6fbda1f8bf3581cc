"""What a resume needs from a run directory: its last intact checkpoint, and what differs.

A run is resumed (:func:`breve.resume`, ``breve run --resume``) from the mission state stored
beside its last segment that is intact (the reader's intact prefix), whose state file matches
its sha256 in the manifest and decodes to a state at that segment's end. It is refused when the
spec it was started with no longer resolves to the same hash, and, unless forced, when the code
(breve's version and git revision, the recorded packages' versions) or the machine's
floating-point fingerprint differ: either would make the resumed log differ from the
uninterrupted one.
"""

from __future__ import annotations

import hashlib

from breve.errors import ResumeError
from breve.runlog.provenance import fingerprint_differences, machine_fingerprint, package_versions
from breve.runlog.writer import SEGMENT_DIR
from breve.sim.state import MissionState
from breve.spec import spec_hash


def checkpoint_of(reader) -> tuple[int, MissionState]:
    """(segments kept, the mission state at their end) for the latest intact checkpoint of the run.

    Raises:
        ResumeError: no segment of the intact prefix carries a state that verifies.
    """
    intact = reader.n_steps
    skipped = []
    for i in range(len(reader.segments) - 1, -1, -1):
        entry = reader.segments[i]
        record = entry.get("state")
        end = entry["first_step"] + entry["n_steps"]
        if record is None or end > intact:
            continue
        path = reader.path / SEGMENT_DIR / record["name"]
        try:
            data = path.read_bytes()
        except OSError as exc:
            skipped.append(f"{record['name']}: {exc.strerror or exc}")
            continue
        if hashlib.sha256(data).hexdigest() != record["sha256"]:
            skipped.append(f"{record['name']}: sha256 mismatch")
            continue
        try:
            state = MissionState.from_bytes(data)
        except ValueError as exc:
            skipped.append(f"{record['name']}: {exc}")
            continue
        if state.step != end:
            skipped.append(f"{record['name']}: a state at step {state.step}, not the segment's end {end}")
            continue
        return i + 1, state
    why = f" ({'; '.join(skipped)})" if skipped else ""
    raise ResumeError(f"{reader.path}: no intact checkpoint to resume from{why}: the run was written without "
                      "checkpoints, or before its first segment was published; run it anew")


def resume_differences(manifest: dict, spec) -> tuple[str | None, list[str]]:
    """(what makes the spec differ, or None; the code and machine differences, one line each)."""
    spec_differs = None
    pinned = manifest.get("spec_sha256")
    here = spec_hash(spec)
    if pinned != here:
        spec_differs = (f"its spec (spec.json) resolves to sha256 {here[:12]}... but the run was started with "
                        f"{str(pinned)[:12]}... (the file was edited, or this breve resolves it differently)")
    prov = manifest.get("provenance") or {}
    out = []
    import breve

    if prov.get("breve") != breve.__version__:
        out.append(f"code: breve {prov.get('breve')!r} started the run, {breve.__version__!r} is here")
    from breve.runlog.provenance import provenance

    now = provenance()
    if prov.get("git_revision") and now.get("git_revision") and prov["git_revision"] != now["git_revision"]:
        out.append(f"code: git revision {prov['git_revision'][:12]} started the run, {now['git_revision'][:12]} is here")
    packages, here_packages = prov.get("packages") or {}, package_versions()
    changed = [f"{name} {packages.get(name)} -> {here_packages.get(name)}" for name in sorted(set(packages) | set(here_packages))
               if packages.get(name) != here_packages.get(name)]
    if changed:
        out.append("code: packages differ (" + ", ".join(changed) + ")")
    machine = fingerprint_differences(prov.get("machine") or {}, machine_fingerprint())
    if machine:
        out.append("machine: " + "; ".join(machine))
    return spec_differs, out
