"""Running a campaign on Dask distributed: attempt directories, bounded retries, resume.

Where the cases run
-------------------
``run_campaign(spec, out_dir)`` picks its cluster in this order:

1. ``scheduler="synchronous"``: no Dask at all, the cases run one after another in this process
   (debugging, and the serial half of the R11 serial-vs-parallel check of docs/reliability.md);
2. ``scheduler=`` a ``distributed.Client`` (used as is), a cluster object, or a scheduler
   address (``tcp://head:8786``), else the ``DASK_SCHEDULER_ADDRESS`` environment variable: a
   ``Client`` joins that cluster, which is left running afterwards;
3. otherwise an embedded ``LocalCluster(n_workers=workers, threads_per_worker=1,
   processes=True)`` (see :func:`local_cluster`; ``workers`` >= 1, default one per available
   CPU), closed at the end.

Joining a cluster by hand (every worker must be able to import the *same* ``breve`` and see
``out_dir`` at the same path, e.g. on a shared file system; relative file paths inside mission
specs, such as a URDF, are resolved in the worker's working directory, so prefer absolute ones)::

    DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES=2 dask scheduler --port 8786
    dask worker tcp://head:8786 --nworkers 8 --nthreads 1      # on each node
    DASK_SCHEDULER_ADDRESS=tcp://head:8786 python -c "..."     # or scheduler="tcp://head:8786"

On SLURM or PBS, :func:`jobqueue_cluster` starts the workers as batch jobs (needs
``pip install dask-jobqueue``)::

    cluster = jobqueue_cluster("slurm", cores=8, processes=8, memory="16GB", walltime="02:00:00",
                               queue="normal", account="myproject")
    cluster.scale(jobs=4)                      # 4 jobs x 8 single-threaded workers
    run_campaign("specs/campaigns/gain_dt_sweep.yaml", "runs/sweep", scheduler=cluster)

One case, one attempt directory
-------------------------------
Each attempt of case ``<id>`` runs :func:`breve.run` into
``cases/.<id>.attempt-<session>-<pid>-<token>`` (hidden; ``pid`` is the worker process's) and,
once the run has *finished* (status ``complete`` or ``diverged``), writes ``case.json`` into it
and renames it to ``cases/<id>`` (an ``interrupted`` run, stopped by SIGTERM under the synchronous
scheduler, is never published: the campaign ends with :class:`~breve.errors.RunInterrupted`). A
worker killed mid-case therefore leaves only a hidden folder (removed when the campaign ends),
never a partial ``cases/<id>`` (R12 of docs/reliability.md; the trap of hats-import#634).
When a killed campaign is run again, each case's furthest dead attempt that carries a
checkpoint (the run log's mission states, ``breve run --resume``) is kept and its case continues
from there instead of from the start, bit-identical (``continued_from_step`` in ``case.json``); an
attempt that cannot be resumed (no checkpoint, another machine or code) is deleted and its case
runs afresh. A worker that dies within a session is not resumed: its case reruns from the start. If two
attempts of one case both finish (a worker presumed dead was not), the second finds
``cases/<id>`` taken and discards its own copy.

Retries (R12 of docs/reliability.md)
------------------------------------
* A *deterministic* failure is recorded once and never retried: an invalid case spec (caught
  before submission), any :class:`~breve.errors.BreveError` in the worker (``ModelError``, ...),
  and a diverged run (published; the divergence is in its log). They are listed in
  ``failures.json``. A worker that resolves a case spec to another hash than the driver (it
  imports another breve) fails the case the same way; other provenance differences (versions,
  git revision) are noted in the case record as ``provenance_differs``.
* A case lost to a dying worker is rescheduled by Dask. The embedded cluster allows
  ``max_attempts - 1`` worker deaths per case (``distributed.scheduler.allowed-failures``; an
  external scheduler uses its own setting, Dask's default 3), then the case is recorded as
  ``lost``. Unexpected exceptions (an ``OSError`` on a flaky share) are retried through the
  task's ``retries=max_attempts - 1``.
* ``attempts`` counts the attempt folders a case started in this session.

Resume
------
Running the same campaign into the same ``out_dir`` skips every case whose ``cases/<id>`` exists
with a final status and the same spec hash; a published case whose spec hash differs is an error
(the folder holds another campaign). Cases that failed before are tried again. Each skipped case's
segments are checked against the sha256 in its manifest first: a case with a corrupt (truncated,
altered, missing) segment is moved aside to ``cases/.<id>.corrupt-<session>`` (kept for
inspection; delete it when done) and run again, and :attr:`CampaignResult.reruns` says so.
"""

from __future__ import annotations

import os
import secrets
import shutil
import socket
import time
import traceback
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from datetime import datetime, timezone
from os import PathLike
from pathlib import Path
from typing import Any

from breve.campaign._files import CampaignError, DirLock, fsync_dir, jsonable, read_json, write_json
from breve.campaign.results import case_metrics, render_summary, results_table, write_results
from breve.campaign.spec import Case, CampaignSpec, load_campaign, plan_cases
from breve.errors import BreveError
from breve.kernels import ensure_warm

__all__ = ["run_campaign", "CampaignResult", "local_cluster", "jobqueue_cluster", "MAX_ATTEMPTS",
           "CASES_DIR", "FINAL_STATUSES", "run_case"]

#: Attempts per case at most (1 + worker deaths tolerated); R12 (docs/reliability.md)
#: bounds retries (Dask's own is 4).
MAX_ATTEMPTS = 3
CASES_DIR = "cases"
SPECS_DIR = "specs"
#: Statuses of a published case directory.
FINAL_STATUSES = ("complete", "diverged")

Progress = Callable[[int, int, "dict | None"], None]


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


# --------------------------------------------------------------------------------------------
# Clusters
# --------------------------------------------------------------------------------------------


def local_cluster(workers: int | None = None, max_attempts: int = MAX_ATTEMPTS, **kw):
    """The embedded cluster: ``LocalCluster(n_workers=workers, threads_per_worker=1,
    processes=True)`` (``workers`` >= 1; None: one per available CPU), its scheduler allowing ``max_attempts - 1`` worker deaths per task, its
    workers without Dask's statistical profiler.

    One thread per worker process: the step loop is serial NumPy/Pinocchio, and separate processes
    keep runs independent (a crash or a leak stays in its worker; the nanny restarts it).
    """
    import dask
    from distributed import LocalCluster

    n = _available_cpus() if workers is None else _check_workers(workers)
    # No dashboard by default, and the scheduler's HTTP endpoint on a free port: the default
    # :8787 may be taken (by another cluster), which only warns and moves.
    kw.setdefault("dashboard_address", None)
    if kw["dashboard_address"] is None:
        kw["scheduler_kwargs"] = {"dashboard_address": "127.0.0.1:0", **(kw.get("scheduler_kwargs") or {})}
    # The scheduler reads allowed-failures when it starts, and each nanny takes the config its
    # worker will run with when it is made, i.e. inside this block. The workers' statistical
    # profiler is off: it samples the task thread's stack every 10 ms, taking the GIL from a
    # mission loop that holds it (see bench/campaign_scaling.py for what it cost).
    settings = {"distributed.scheduler.allowed-failures": max(0, max_attempts - 1),
                "distributed.worker.profile.enabled": False}
    with dask.config.set(settings):
        return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, **kw)


def _check_workers(workers) -> int:
    """``workers`` if it is a whole number >= 1; else a CampaignError (a cluster of no workers
    waits forever, and 0 is no way to say "one per core": leave ``workers`` out for that)."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise CampaignError(f"workers (--workers N) must be a whole number >= 1, got {workers!r}; leave it out "
                            "for one worker per available core")
    return workers


def _available_cpus() -> int:
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def jobqueue_cluster(kind: str, **kw):
    """A dask-jobqueue cluster whose workers are batch jobs: ``kind`` is ``"slurm"``, ``"pbs"``,
    ``"sge"``, ``"lsf"``, ``"htcondor"`` or ``"oar"``; ``kw`` go to its constructor (``cores``,
    ``processes``, ``memory``, ``walltime``, ``queue``, ``account``, ``job_extra_directives``, ...).

    Call ``cluster.scale(jobs=N)`` and pass ``cluster.scheduler_address`` (or the cluster's
    ``Client``) to :func:`run_campaign`. Set ``processes`` equal to ``cores`` for single-threaded
    workers, as the embedded cluster uses.

    Raises:
        CampaignError: dask-jobqueue is not installed, or ``kind`` is unknown.
    """
    try:
        import dask_jobqueue
    except ImportError:
        raise CampaignError("jobqueue_cluster needs dask-jobqueue: pip install dask-jobqueue "
                            "(or start 'dask scheduler' and 'dask worker' yourself and pass scheduler=...)") from None
    classes = {"slurm": "SLURMCluster", "pbs": "PBSCluster", "sge": "SGECluster", "lsf": "LSFCluster",
               "htcondor": "HTCondorCluster", "oar": "OARCluster"}
    if kind.lower() not in classes:
        raise CampaignError(f"unknown jobqueue kind {kind!r}; one of {', '.join(classes)}")
    return getattr(dask_jobqueue, classes[kind.lower()])(**kw)


# --------------------------------------------------------------------------------------------
# One case (runs on a worker)
# --------------------------------------------------------------------------------------------


def _attempt_prefix(case_id: str, session: str) -> str:
    return f".{case_id}.attempt-{session}-"


#: A killed driver's attempt kept for its checkpoint: ``cases/.<id>.resume-<token>``.
_RESUME_TAG = ".resume-"


def _resumable(path: Path) -> int:
    """Steps a dead attempt could be resumed at (its last verified checkpoint, as a resume finds
    it: :func:`breve.sim.resume.checkpoint_of`), 0 when it cannot."""
    from breve.errors import ResumeError
    from breve.runlog import RunLogError, open_run
    from breve.sim.resume import checkpoint_of

    try:
        reader = open_run(path)
        if reader.status not in ("incomplete", "interrupted", "failed"):
            return 0
        return checkpoint_of(reader)[1].step
    except (ResumeError, RunLogError, OSError, KeyError, TypeError):
        return 0


def _keep_resumable(cases_dir: Path) -> None:
    """Of the attempts a dead driver left, keep each case's furthest one that has a checkpoint as
    ``.<id>.resume-<token>`` (a case of the next session resumes it); delete the rest."""
    best: dict[str, tuple[int, Path]] = {}
    for p in cases_dir.iterdir():
        if not p.name.startswith(".") or (".attempt-" not in p.name and _RESUME_TAG not in p.name):
            continue
        case_id = p.name[1:].split(".attempt-")[0].split(_RESUME_TAG)[0]
        steps = _resumable(p)
        if steps and steps > best.get(case_id, (0, None))[0]:
            if case_id in best:
                shutil.rmtree(best[case_id][1], ignore_errors=True)
            best[case_id] = (steps, p)
        else:
            shutil.rmtree(p, ignore_errors=True)
    for case_id, (_, p) in best.items():
        if _RESUME_TAG not in p.name:
            os.rename(p, cases_dir / f".{case_id}{_RESUME_TAG}{secrets.token_hex(3)}")


def _claim_resumable(cases_dir: Path, case_id: str, attempt: Path) -> bool:
    """Move the case's kept attempt (if any) to ``attempt``; True when this attempt got it (the
    rename is atomic: of two workers only one claims it)."""
    for p in cases_dir.glob(f".{case_id}{_RESUME_TAG}*"):
        try:
            os.rename(p, attempt)
            return True
        except OSError:
            continue
    return False


def _count_attempts(cases_dir: Path, case_id: str, session: str) -> int:
    prefix = _attempt_prefix(case_id, session)
    return sum(1 for p in cases_dir.iterdir() if p.name.startswith(prefix))


def _check_same_resolution(payload: Mapping[str, Any], worker: str) -> None:
    """The worker must resolve the case spec to the driver's hash: a worker importing another
    breve (an older install on a node, a checkout edited mid-campaign) would otherwise run, and
    publish under this case id, something else than what the campaign planned."""
    from breve.spec import load_spec, spec_hash

    got = spec_hash(load_spec(payload["spec"]))
    if got != payload["spec_sha256"]:
        raise CampaignError(
            f"worker {worker} resolves case {payload['case_id']} to spec sha256 {got[:12]}, the driver to "
            f"{payload['spec_sha256'][:12]}: driver and workers run different breve versions (or the code "
            "changed during the campaign); restart the workers from the same install")


def _republished(final: Path, cases_dir: Path, case_id: str, session: str) -> dict:
    """The published record of a case that another attempt finished first, its attempt count
    raised by this attempt and any dead ones (``case.json`` is rewritten to match)."""
    record = read_json(final / "case.json")
    record["attempts"] = (record.get("attempts") or 1) + 1 + _count_attempts(cases_dir, case_id, session)
    write_json(final / "case.json", record)
    return record


def _resume_or_run(breve, payload: Mapping[str, Any], attempt: Path, claimed: bool, record: dict):
    """Resume the claimed attempt from its checkpoint when it is this case's run and it can be
    (``record["continued_from_step"]`` says where), else run the case afresh into ``attempt``."""
    from breve.errors import ResumeError
    from breve.runlog import RunLogError, open_run

    record["continued_from_step"] = None
    if claimed:
        try:
            if open_run(attempt).manifest.get("spec_sha256") != payload["spec_sha256"]:
                raise ResumeError("another spec")
            result = breve.resume(attempt)
            record["continued_from_step"] = open_run(attempt).manifest["resumed"][-1]["step"]
            return result
        except (ResumeError, RunLogError):
            shutil.rmtree(attempt, ignore_errors=True)
            attempt.mkdir()
    return breve.run(payload["spec"], out=attempt)


def run_case(payload: Mapping[str, Any]) -> dict:
    """Run one case into a fresh attempt folder and publish it; returns the case record.

    ``payload``: ``case_id``, ``cases_dir``, ``session``, ``spec`` (resolved spec, JSON form) and
    the record fields known before the run (``index``, ``values``, ``seed``, ``spec_sha256``).

    A :class:`~breve.errors.BreveError` is caught and returned as a ``failed`` record (not
    retried); any other exception propagates so that the executor may retry it.
    """
    import breve
    from breve.console import one_line_warnings
    from breve.runlog import open_run
    from breve.runlog.provenance import session_git

    cases_dir = Path(payload["cases_dir"])
    case_id, session = payload["case_id"], payload["session"]
    record = {k: payload[k] for k in ("case_id", "index", "values", "seed", "spec_sha256")}
    record.update(worker=f"{socket.gethostname()}:{os.getpid()}", resumed=False, error=None)
    if not cases_dir.is_dir():
        return {**record, "status": "failed", "attempts": 1, "run_dir": None,
                "error": {"kind": "CampaignError", "message": f"{cases_dir} is not visible on worker "
                          f"{record['worker']}; out_dir must be on a file system every worker shares"}}
    final = cases_dir / case_id
    if (final / "case.json").is_file():
        # An earlier attempt published the case, then its worker died before reporting back.
        return _republished(final, cases_dir, case_id, session)
    # The worker's pid in the name says whose attempt it was (and lets a test kill that worker).
    attempt = cases_dir / f"{_attempt_prefix(case_id, session)}{os.getpid()}-{secrets.token_hex(3)}"
    # a killed campaign's attempt of this case with a checkpoint is continued; else a fresh one
    # (made here: it counts the attempt even if the worker dies before the run opens its log)
    claimed = _claim_resumable(cases_dir, case_id, attempt)
    if not claimed:
        attempt.mkdir()
    t0 = time.perf_counter()
    try:
        _check_same_resolution(payload, record["worker"])
        # `warning: ...` as breve run prints it, also in a worker process; git asked once per worker
        with one_line_warnings(), session_git(session):
            result = _resume_or_run(breve, payload, attempt, claimed, record)
    except BreveError as exc:
        shutil.rmtree(attempt, ignore_errors=True)
        return {**record, "status": "failed", "attempts": _count_attempts(cases_dir, case_id, session) + 1,
                "run_dir": None, "case_wall_s": time.perf_counter() - t0,
                "error": {"kind": type(exc).__name__, "message": str(exc)}}
    if result.status not in FINAL_STATUSES:
        # "interrupted": SIGTERM stopped the run (only a run in the main thread, i.e. the synchronous
        # scheduler, sees signals; SIGINT raised in breve.run already). Not finished, so never
        # published nor recorded: the campaign ends here (RunInterrupted, a KeyboardInterrupt, passes
        # every `except Exception`), the hidden attempt is removed by the next session, which reruns it.
        result.raise_if_interrupted()
        raise CampaignError(f"case {case_id}: breve.run returned status {result.status!r}, which is never published")
    record.update(case_metrics(attempt))
    theirs = open_run(attempt).manifest.get("provenance") or {}
    mine = payload.get("provenance") or {}
    differs = sorted(k for k in ("breve", "numpy", "pinocchio", "python", "git_revision", "git_dirty")
                     if k in mine and theirs.get(k) != mine.get(k))
    if differs:   # recorded, not fatal: the spec hash check above guards the inputs
        record["provenance_differs"] = {k: {"driver": mine.get(k), "worker": theirs.get(k)} for k in differs}
    record.update(status=result.status, attempts=_count_attempts(cases_dir, case_id, session),
                  run_dir=f"{CASES_DIR}/{case_id}", case_wall_s=time.perf_counter() - t0)
    if result.status == "diverged":
        div = result.outcome.divergence
        record["error"] = {"kind": "diverged", "message": div.as_dict()["message"] if div else "diverged"}
    write_json(attempt / "case.json", record)
    try:
        os.rename(attempt, final)   # atomic; refuses a non-empty cases/<id>
    except OSError:
        if (final / "case.json").is_file():   # another attempt of this case published first
            shutil.rmtree(attempt, ignore_errors=True)
            return _republished(final, cases_dir, case_id, session)
        raise
    fsync_dir(cases_dir)
    return record


# --------------------------------------------------------------------------------------------
# The campaign
# --------------------------------------------------------------------------------------------


@dataclass
class CampaignResult:
    """What :func:`run_campaign` returns.

    Attributes:
        out_dir: the campaign folder.
        spec: the campaign spec.
        cases: the planned cases, in order.
        records: one record per case, in case order (the rows of the results table).
        n_run: cases run in this session (attempted, whatever the outcome).
        n_resumed: cases skipped because they were already published.
        wall_time: wall time of this session [s].
        entropy: the seed entropy.
        reruns: one line per published case found corrupt on resume and run again (its id, the
            corrupt segments, where the corrupt copy was moved).
    """

    out_dir: Path
    spec: CampaignSpec
    cases: list[Case]
    records: list[dict]
    n_run: int
    n_resumed: int
    wall_time: float
    entropy: int
    scheduler: str = ""
    paths: dict[str, Path] = field(default_factory=dict)
    reruns: list[str] = field(default_factory=list)

    @property
    def failures(self) -> list[dict]:
        """Records of cases that did not complete (failed, lost, diverged)."""
        return [r for r in self.records if r["status"] != "complete"]

    @property
    def ok(self) -> bool:
        return not self.failures

    def record(self, case_id: str) -> dict:
        for rec in self.records:
            if rec["case_id"] == case_id:
                return rec
        raise KeyError(case_id)

    def run_dir(self, case_id: str) -> Path:
        return self.out_dir / CASES_DIR / case_id

    def rows(self) -> list[dict]:
        return results_table(self.records, self.spec.axis_keys).to_pylist()

    def render(self, width: int = 120) -> str:
        """The compact summary table as plain text (every column: ``paths["csv"]``)."""
        return render_summary(self.rows(), self.spec.axis_keys, self.title, width)

    @property
    def title(self) -> str:
        n_ok = sum(r["status"] == "complete" for r in self.records)
        rerun = f" ({len(self.reruns)} of them corrupt, run again)" if self.reruns else ""
        return (f"campaign {self.spec.name}: {n_ok}/{len(self.records)} complete, {self.n_run} run{rerun}, "
                f"{self.n_resumed} resumed, {self.wall_time:.1f} s")


def _failure_entry(rec: Mapping) -> dict:
    return {"case_id": rec["case_id"], "status": rec["status"], "attempts": rec.get("attempts"),
            "retried": (rec.get("attempts") or 0) > 1, "kind": (rec.get("error") or {}).get("kind"),
            "message": (rec.get("error") or {}).get("message"), "seed": rec.get("seed"),
            "values": rec.get("values"), "spec_sha256": rec.get("spec_sha256")}


def _clean_stale(cases_dir: Path, session: str | None = None) -> None:
    """Remove hidden attempt and staging folders (of ``session`` only, when given)."""
    for p in cases_dir.iterdir():
        if not p.name.startswith("."):
            continue
        if ".attempt-" in p.name and (session is None or f".attempt-{session}-" in p.name):
            shutil.rmtree(p, ignore_errors=True)


def _published(case: Case, cases_dir: Path, session: str, reruns: list[str]) -> dict | None:
    """The record of an already published case, None if it must run; raises on a spec hash
    mismatch. A published case with a corrupt segment is moved aside (unpublished) and must run:
    a message saying so is appended to ``reruns``."""
    from breve.runlog import RunLogError, open_run

    final = cases_dir / case.case_id
    if not final.exists():
        return None
    try:
        reader = open_run(final, strict=True)
    except RunLogError as exc:
        raise CampaignError(f"{final} is not a readable run ({exc}); delete it to run the case again") from None
    if reader.status not in FINAL_STATUSES:
        raise CampaignError(f"{final} has status {reader.status}, which is never published; delete it")
    if reader.manifest.get("spec_sha256") != case.spec_sha256:
        raise CampaignError(
            f"{final} was run from another spec (sha256 {reader.manifest.get('spec_sha256')}, this campaign's "
            f"case has {case.spec_sha256}): out_dir holds a different campaign; choose a new out_dir")
    corrupt = reader.corrupt_segments   # reads and hashes every segment
    if corrupt:
        aside = cases_dir / f".{case.case_id}.corrupt-{session}"
        os.rename(final, aside)   # unpublished at once: a crash from here on reruns the case too
        fsync_dir(cases_dir)
        which = "; ".join(f"{c.name} corrupt ({c.reason}, steps {c.steps})" for c in corrupt)
        reruns.append(f"{case.case_id}: {which}; run again, the corrupt copy moved aside to {aside} "
                      "(delete it when done)")
        return None
    path = final / "case.json"
    record = read_json(path) if path.is_file() else {
        **case_metrics(final), "case_id": case.case_id, "index": case.index, "values": case.values,
        "seed": case.seed, "spec_sha256": case.spec_sha256, "attempts": None, "error": None,
        "run_dir": f"{CASES_DIR}/{case.case_id}"}
    return {**record, "resumed": True}


def _spec_failure(case: Case) -> dict:
    return {"case_id": case.case_id, "index": case.index, "values": case.values, "seed": case.seed,
            "spec_sha256": None, "status": "failed", "attempts": 1, "resumed": False, "run_dir": None,
            "error": {"kind": "SpecError", "message": case.error}}


def _lost(case: Case, cases_dir: Path, session: str, exc: BaseException) -> dict:
    from distributed import KilledWorker

    kind = "lost" if isinstance(exc, KilledWorker) else "failed"
    message = (f"workers died {type(exc).__name__}: {exc}" if kind == "lost"
               else "".join(traceback.format_exception_only(type(exc), exc)).strip())
    return {"case_id": case.case_id, "index": case.index, "values": case.values, "seed": case.seed,
            "spec_sha256": case.spec_sha256, "status": kind, "resumed": False, "run_dir": None,
            "attempts": max(1, _count_attempts(cases_dir, case.case_id, session)),
            "error": {"kind": type(exc).__name__, "message": message}}


def _connect(workers: int | None, scheduler, max_attempts: int):
    """(client, things to close, description) for the scheduler argument."""
    from distributed import Client

    if scheduler is not None and not isinstance(scheduler, str):
        if hasattr(scheduler, "submit"):   # a Client: used as is, left open
            return scheduler, [], f"client {getattr(scheduler, 'scheduler', None) and scheduler.scheduler.address}"
        if hasattr(scheduler, "scheduler_address"):   # a cluster object (LocalCluster, SLURMCluster)
            client = Client(scheduler, set_as_default=False)
            return client, [client], f"cluster {scheduler.scheduler_address}"
        raise CampaignError(f"scheduler must be 'synchronous', an address, a Client or a cluster, "
                            f"got {type(scheduler).__name__}")
    address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS")
    if address:
        client = Client(address, timeout="30s", set_as_default=False)
        return client, [client], f"scheduler {address}"
    cluster = local_cluster(workers, max_attempts)
    client = Client(cluster, set_as_default=False)
    return client, [client, cluster], f"LocalCluster({len(cluster.workers)} workers)"


def _refuse_a_spawned_import() -> None:
    """A CampaignError when this call comes from the top level of a script that a spawned process
    is importing: Dask's worker processes import the script that started them again, as module
    ``__mp_main__``, so a script that calls :func:`run_campaign` outside an
    ``if __name__ == "__main__":`` block would start a second driver in every worker."""
    import sys

    frame = sys._getframe(2)   # the caller of run_campaign, then outward
    while frame is not None:
        if frame.f_code.co_name == "<module>" and frame.f_globals.get("__name__") == "__mp_main__":
            where = frame.f_globals.get("__file__") or "the script"
            raise CampaignError(f"{where}: run_campaign was called while a worker process imported this script; "
                                "put the call under `if __name__ == \"__main__\":` (Dask's worker processes import "
                                "the script that started them again)")
        frame = frame.f_back


def run_campaign(
    campaign: str | PathLike[str] | Mapping | CampaignSpec,
    out_dir: str | PathLike[str],
    workers: int | None = None,
    scheduler: Any = None,
    progress: Progress | None = None,
    extra_overrides: Iterable[str] | None = None,
    *,
    max_attempts: int = MAX_ATTEMPTS,
) -> CampaignResult:
    """Run every case of a campaign into ``out_dir`` and write its results.

    Args:
        campaign: campaign file, mapping or :class:`CampaignSpec`.
        out_dir: campaign folder (created; an existing one is resumed).
        workers: worker processes of the embedded cluster, >= 1 (default None: one per CPU
            available to this process).
        scheduler: ``"synchronous"``, a scheduler address, a ``distributed.Client`` or a cluster
            object (``LocalCluster``, a dask-jobqueue cluster), or None (the
            ``DASK_SCHEDULER_ADDRESS`` variable, else the embedded cluster); see the module doc.
            ``workers`` only sizes the embedded cluster.
        progress: called as ``progress(done, total, record)`` as cases end (``record`` None for
            the first call, which counts the resumed cases).
        extra_overrides: ``dotted.key=value`` applied to every case after the campaign's own.
        max_attempts: attempts per case at most (embedded cluster; see the module doc).

    Returns:
        :class:`CampaignResult`. Failed cases do not raise: they are in ``failures.json``.

    Raises:
        SpecError: the campaign spec is invalid (or every case is).
        CampaignError: ``out_dir`` holds another campaign or another driver is using it.
    """
    t_start = time.perf_counter()
    _refuse_a_spawned_import()
    if workers is not None:
        _check_workers(workers)   # before anything is written
    spec = load_campaign(campaign)
    cases = plan_cases(spec, extra_overrides)
    out = Path(out_dir)
    cases_dir = out / CASES_DIR
    cases_dir.mkdir(parents=True, exist_ok=True)
    (out / SPECS_DIR).mkdir(exist_ok=True)
    session = f"{datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%S')}-{secrets.token_hex(3)}"
    scheduler_text = "synchronous" if scheduler == "synchronous" else ""

    with DirLock(out):
        _keep_resumable(cases_dir)   # attempts of a driver that died: kept where a checkpoint continues them
        records: dict[str, dict] = {}
        pending: list[Case] = []
        reruns: list[str] = []
        for case in cases:
            if case.error:
                records[case.case_id] = _spec_failure(case)
                continue
            done = _published(case, cases_dir, session, reruns)
            if done is not None:
                records[case.case_id] = done
            else:
                pending.append(case)
        n_resumed = len(records) - sum(1 for c in cases if c.error)
        _write_case_specs(out, cases)
        manifest = _manifest(out, spec, cases, session, extra_overrides, max_attempts)
        write_json(out / "campaign.json", manifest)

        total = len(cases)
        done_count = len(records)
        if pending:
            # Compile once here (a process per group), so that the workers load the cache
            # instead of each compiling.
            ensure_warm()
        if progress is not None:
            progress(done_count, total, None)
        payloads = [{"case_id": c.case_id, "index": c.index, "values": c.values, "seed": c.seed,
                     "spec_sha256": c.spec_sha256, "spec": c.spec.model_dump(mode="json"),
                     "cases_dir": str(cases_dir.resolve()), "session": session,
                     "provenance": manifest["provenance"]} for c in pending]
        by_id = {c.case_id: c for c in pending}

        def finished(rec: dict) -> None:
            nonlocal done_count
            records[rec["case_id"]] = rec
            done_count += 1
            if progress is not None:
                progress(done_count, total, rec)

        if scheduler == "synchronous":
            for payload in payloads:
                try:
                    finished(run_case(payload))
                except Exception as exc:   # noqa: BLE001 - recorded, like the distributed path
                    finished(_lost(by_id[payload["case_id"]], cases_dir, session, exc))
        elif payloads:
            client, closers, scheduler_text = _connect(workers, scheduler, max_attempts)
            try:
                futures = {client.submit(run_case, p, key=f"breve-case-{p['case_id']}-{session}", pure=False,
                                         retries=max(0, max_attempts - 1)): p["case_id"] for p in payloads}
                from distributed import as_completed

                for fut in as_completed(futures, loop=client.loop):
                    case_id = futures[fut]
                    try:
                        rec = fut.result()
                    except Exception as exc:   # noqa: BLE001 - KilledWorker or an error after retries
                        rec = _lost(by_id[case_id], cases_dir, session, exc)
                    finished(rec)
            finally:
                for thing in closers:
                    thing.close()
        _clean_stale(cases_dir, session)
        for p in cases_dir.glob(f".*{_RESUME_TAG}*"):   # kept for a case published before: not needed
            shutil.rmtree(p, ignore_errors=True)

        ordered = [records[c.case_id] for c in cases]
        wall = time.perf_counter() - t_start
        result = CampaignResult(out, spec, cases, ordered, len(pending), n_resumed, wall,
                                spec.resolved_entropy, scheduler_text, reruns=reruns)
        result.paths = _write_outputs(result, manifest, session)
    return result


def _write_case_specs(out: Path, cases: list[Case]) -> None:
    """``specs/<case_id>.json``: each case's resolved spec (or its error), for replay of any case."""
    for case in cases:
        path = out / SPECS_DIR / f"{case.case_id}.json"
        entry = {**case.to_json(), "spec": None if case.spec is None else case.spec.model_dump(mode="json")}
        if path.is_file():
            try:
                if read_json(path) == jsonable(entry):
                    continue
            except ValueError:
                pass
        write_json(path, entry)


def _manifest(out: Path, spec: CampaignSpec, cases: list[Case], session: str, extra, max_attempts: int) -> dict:
    from breve.runlog import provenance

    previous = {}
    if (out / "campaign.json").is_file():
        try:
            previous = read_json(out / "campaign.json")
        except ValueError:
            previous = {}
    sessions = list(previous.get("sessions", []))
    sessions.append({"session": session, "started": _now(), "extra_overrides": list(extra or []),
                     "max_attempts": max_attempts})
    return {
        "format": "breve.campaign",
        "format_version": 1,
        "name": spec.name,
        "campaign": spec.to_json(),
        "source": spec.source,
        "entropy": spec.resolved_entropy,
        "entropy_source": "given" if spec.entropy is not None else "sha256(name)[:16]",
        "axis_keys": spec.axis_keys,
        "n_cases": len(cases),
        "cases": [c.to_json() for c in cases],
        "provenance": provenance(),
        "sessions": sessions,
    }


def _write_outputs(result: CampaignResult, manifest: dict, session: str) -> dict[str, Path]:
    out = result.out_dir
    table = results_table(result.records, result.spec.axis_keys)
    parquet, csv = write_results(table, out)
    failures = out / "failures.json"
    write_json(failures, [_failure_entry(r) for r in result.records if r["status"] != "complete"])
    manifest["sessions"][-1].update(finished=_now(), wall_time_s=result.wall_time, n_run=result.n_run,
                                    n_resumed=result.n_resumed, scheduler=result.scheduler,
                                    n_complete=sum(r["status"] == "complete" for r in result.records))
    write_json(out / "campaign.json", manifest)
    return {"results": parquet, "csv": csv, "failures": failures, "manifest": out / "campaign.json"}
