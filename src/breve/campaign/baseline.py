"""Pinned baselines: a run's array hashes (and arrays) kept to compare later runs against.

``<store>/<name>.json`` (small, reviewable; the default store is :data:`DEFAULT_STORE`,
``runs/baselines/``, which git ignores: pass a store of your own, e.g. ``--store baselines``, to
keep baselines under version control)::

    {"format": "breve.baseline", "format_version": 1, "name", "created",
     "run": {"path", "status", "n_steps", "spec_sha256", "provenance"},   # the pinned run
     "spec": {...resolved mission spec...},      # re-run when no run is given to check
     "signals": {"<name>": {"sha256", "dtype", "shape" (per step), "n_steps"}, ...},
     "arrays": "<name>.npz", "provenance": {...at pin time...}}

``<store>/<name>.npz`` holds the arrays themselves (``np.savez_compressed``, read back with
``allow_pickle=False``) so a changed signal can report how much it changed. The hash is the
verdict (R11 of docs/reliability.md: same spec, seed, versions and platform give identical bytes);
the diffs say where.
"""

from __future__ import annotations

import io
import re
import shutil
import tempfile
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from breve.campaign._files import CampaignError, read_json, write_json
from breve.spec.schema import RUNS_DIR

__all__ = ["pin_baseline", "check_baseline", "BaselineDiff", "SignalDiff", "BaselineError", "DEFAULT_STORE"]

#: Default folder of baselines: under the default runs folder (``logging.out_dir``), like every
#: other default output of breve.
DEFAULT_STORE = Path(RUNS_DIR) / "baselines"

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")


class BaselineError(CampaignError):
    """A baseline is missing, unreadable, or cannot be pinned as asked."""


def _paths(name: str, store: Path) -> tuple[Path, Path]:
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise BaselineError(f"baseline name {name!r} must match [A-Za-z0-9][A-Za-z0-9._-]* (it is a file name)")
    store = Path(store)
    return store / f"{name}.json", store / f"{name}.npz"


def pin_baseline(run_dir: Path | str, name: str, store: Path | str = DEFAULT_STORE, *,
                 force: bool = False) -> Path:
    """Record the run's array hashes, shapes, spec (and hash) and provenance as baseline ``name``.

    Args:
        run_dir: a finished run directory (status complete or diverged).
        name: baseline name (a file name: letters, digits, ``._-``).
        store: folder of baselines (created).
        force: replace an existing baseline of that name.

    Returns:
        Path of ``<store>/<name>.json`` (its arrays are in ``<name>.npz`` beside it).
    """
    from breve.runlog import open_run, provenance

    json_path, npz_path = _paths(name, Path(store))
    if json_path.exists() and not force:
        raise BaselineError(f"{json_path} exists; pass force=True (--force) to pin over it")
    reader = open_run(run_dir)
    if reader.status not in ("complete", "diverged"):
        raise BaselineError(f"{run_dir}: status {reader.status}; only a finished run can be a baseline")
    hashes = reader.array_hashes()
    schema = reader.schema
    signals = {n: {"sha256": hashes[n], "dtype": schema[n].dtype, "shape": list(schema[n].shape),
                   "n_steps": reader.n_steps} for n in reader.signals()}
    json_path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez_compressed(buf, **{n: np.ascontiguousarray(reader.signal(n)) for n in reader.signals()})
    tmp = npz_path.with_name(f".{npz_path.name}.tmp")
    tmp.write_bytes(buf.getvalue())
    tmp.replace(npz_path)
    doc = {
        "format": "breve.baseline",
        "format_version": 1,
        "name": name,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "run": {"path": str(Path(run_dir).resolve()), "status": reader.status, "n_steps": reader.n_steps,
                "spec_sha256": reader.manifest.get("spec_sha256"),
                "provenance": reader.manifest.get("provenance")},
        "spec": reader.spec,
        "signals": signals,
        "arrays": npz_path.name,
        "provenance": provenance(),
    }
    write_json(json_path, doc)
    return json_path


@dataclass(frozen=True)
class SignalDiff:
    """One signal against the baseline.

    Attributes:
        name: signal name.
        status: ``identical``, ``changed``, ``missing`` (pinned, not in the run) or ``added``.
        max_abs: max |run - pinned| over the common steps, in the signal's unit (changed only,
            when the pinned arrays are available and the per-step shapes agree).
        max_rel: ``max_abs / max |pinned|`` (relative to the signal's peak; 0 when both are 0).
        first_step: first step at which the signals differ.
        note: shape or length changes.
    """

    name: str
    status: str
    max_abs: float | None = None
    max_rel: float | None = None
    first_step: int | None = None
    note: str = ""

    def to_json(self) -> dict:
        return {"name": self.name, "status": self.status, "max_abs": self.max_abs, "max_rel": self.max_rel,
                "first_step": self.first_step, "note": self.note}


@dataclass
class BaselineDiff:
    """A run compared with a pinned baseline, signal by signal."""

    name: str
    run_dir: Path | None
    signals: list[SignalDiff]
    spec_sha256_pinned: str | None
    spec_sha256_run: str | None
    n_steps_pinned: int | None
    n_steps_run: int | None
    rerun: bool = False
    notes: list[str] = field(default_factory=list)

    def _names(self, status: str) -> list[str]:
        return [s.name for s in self.signals if s.status == status]

    @property
    def identical(self) -> bool:
        """Every pinned signal is present with the same hash and no signal was added."""
        return all(s.status == "identical" for s in self.signals)

    @property
    def changed(self) -> list[str]:
        return self._names("changed")

    @property
    def missing(self) -> list[str]:
        return self._names("missing")

    @property
    def added(self) -> list[str]:
        return self._names("added")

    def signal(self, name: str) -> SignalDiff:
        for s in self.signals:
            if s.name == name:
                return s
        raise KeyError(name)

    def to_json(self) -> dict:
        return {"name": self.name, "identical": self.identical,
                "run_dir": None if self.run_dir is None else str(self.run_dir),
                "rerun": self.rerun, "spec_sha256": {"pinned": self.spec_sha256_pinned, "run": self.spec_sha256_run},
                "n_steps": {"pinned": self.n_steps_pinned, "run": self.n_steps_run},
                "changed": self.changed, "missing": self.missing, "added": self.added,
                "signals": [s.to_json() for s in self.signals], "notes": self.notes}

    def render(self, width: int = 110) -> str:
        """Readable text: the verdict, what differs (largest change first), then a count of the rest."""
        n_same = len(self._names("identical"))
        head = [f"baseline '{self.name}': {'IDENTICAL' if self.identical else 'DIFFERS'} "
                f"({n_same} of {len(self.signals)} signals identical; changed {len(self.changed)}, "
                f"missing {len(self.missing)}, added {len(self.added)})"]
        where = "a re-run of the pinned spec" if self.rerun else str(self.run_dir)
        head.append(f"  run: {where}")
        same_spec = self.spec_sha256_pinned == self.spec_sha256_run
        head.append(f"  spec sha256: {'same' if same_spec else 'differs'} "
                    f"(pinned {str(self.spec_sha256_pinned)[:12]}, run {str(self.spec_sha256_run)[:12]})")
        if self.n_steps_pinned != self.n_steps_run:
            head.append(f"  steps: pinned {self.n_steps_pinned}, run {self.n_steps_run}")
        head.extend(f"  note: {n}" for n in self.notes)
        text = "\n".join(head) + "\n"
        diffs = [s for s in self.signals if s.status != "identical"]
        if not diffs:
            return text
        order = {"changed": 0, "missing": 1, "added": 2}
        diffs.sort(key=lambda s: (order[s.status], -(s.max_rel if s.max_rel is not None else -1.0), s.name))
        table = Table(show_edge=False, pad_edge=False, box=None)
        for col, justify in (("signal", "left"), ("status", "left"), ("max abs diff", "right"),
                             ("max rel diff", "right"), ("first step", "right"), ("note", "left")):
            table.add_column(col, justify=justify)
        for s in diffs:
            table.add_row(s.name, s.status, "-" if s.max_abs is None else f"{s.max_abs:.3e}",
                          "-" if s.max_rel is None else f"{s.max_rel:.3e}",
                          "-" if s.first_step is None else str(s.first_step), s.note)
        console = Console(record=True, width=width, file=io.StringIO(), color_system=None)
        console.print(table)
        return text + console.export_text()


def _load_arrays(path: Path) -> dict[str, np.ndarray] | None:
    if not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def _diff_arrays(name: str, pinned: np.ndarray, run: np.ndarray) -> SignalDiff:
    if pinned.shape[1:] != run.shape[1:]:
        return SignalDiff(name, "changed", note=f"per-step shape {pinned.shape[1:]} -> {run.shape[1:]}")
    n = min(len(pinned), len(run))
    note = f"steps {len(pinned)} -> {len(run)}; compared the first {n}" if len(pinned) != len(run) else ""
    a = pinned[:n].astype(np.float64) if pinned.dtype == bool else pinned[:n]
    b = run[:n].astype(np.float64) if run.dtype == bool else run[:n]
    diff = np.abs(np.asarray(b, dtype=np.float64) - np.asarray(a, dtype=np.float64))
    if n == 0:
        return SignalDiff(name, "changed", note=note)
    per_step = diff.reshape(n, -1).max(axis=1) if diff.ndim > 1 else diff
    nz = np.flatnonzero(per_step > 0)
    max_abs = float(diff.max())
    peak = float(np.abs(np.asarray(a, dtype=np.float64)).max())
    max_rel = max_abs / peak if peak > 0 else (0.0 if max_abs == 0 else float("inf"))
    if max_abs == 0 and not note:
        note = "bytes differ but values are equal (signed zeros or dtype)"
    return SignalDiff(name, "changed", max_abs, max_rel, int(nz[0]) if nz.size else None, note)


def check_baseline(name: str, run_dir: Path | str | None = None, store: Path | str = DEFAULT_STORE, *,
                   out: Path | str | None = None) -> BaselineDiff:
    """Compare a run with baseline ``name``.

    Args:
        name: the baseline (``<store>/<name>.json``).
        run_dir: the run to check; None re-runs the pinned spec (into ``out``, default a temporary
            folder removed afterwards).
        store: folder of baselines.

    Returns:
        :class:`BaselineDiff`; ``.identical`` is the verdict, ``.render()`` the report.
    """
    from breve.runlog import open_run

    json_path, _ = _paths(name, Path(store))
    if not json_path.is_file():
        known = sorted(p.stem for p in Path(store).glob("*.json")) if Path(store).is_dir() else []
        raise BaselineError(f"no baseline '{name}' in {store}" + (f"; it has {', '.join(known)}" if known else ""))
    try:
        doc = read_json(json_path)
        pinned_signals = doc["signals"]
    except (ValueError, KeyError) as exc:
        raise BaselineError(f"{json_path} is not a baseline file ({exc})") from None
    tmp = None
    rerun = run_dir is None
    if rerun:
        import breve

        if out is None:
            tmp = Path(tempfile.mkdtemp(prefix=f"breve-baseline-{name}-"))
            target = tmp / "run"
        else:
            target = Path(out)
        result = breve.run(doc["spec"], out=target)
        result.raise_if_interrupted()   # SIGTERM: a partial rerun is not compared with the baseline
        run_dir = result.run_dir
    try:
        reader = open_run(run_dir)
        hashes = reader.array_hashes()
        arrays = _load_arrays(json_path.with_name(doc.get("arrays", f"{name}.npz")))
        notes = [] if arrays is not None else ["pinned arrays (.npz) not found: changes have no magnitudes"]
        diffs = []
        for sig, info in pinned_signals.items():
            if sig not in hashes:
                diffs.append(SignalDiff(sig, "missing"))
            elif hashes[sig] == info["sha256"]:
                diffs.append(SignalDiff(sig, "identical"))
            elif arrays is not None and sig in arrays:
                diffs.append(_diff_arrays(sig, arrays[sig], np.asarray(reader.signal(sig))))
            else:
                diffs.append(SignalDiff(sig, "changed"))
        diffs.extend(SignalDiff(sig, "added") for sig in hashes if sig not in pinned_signals)
        return BaselineDiff(name, None if tmp is not None else Path(run_dir), diffs,
                            doc.get("run", {}).get("spec_sha256"), reader.manifest.get("spec_sha256"),
                            doc.get("run", {}).get("n_steps"), reader.n_steps, rerun=rerun,
                            notes=notes)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
