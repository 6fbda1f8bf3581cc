"""The Python entry point: ``breve.run(spec)`` runs one mission into a run directory."""

from __future__ import annotations

import re
import signal
import time
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from breve.control.digital import dt_mu_max_note
from breve.errors import ResumeError, RunInterrupted, SpecError
from breve.guidance.plan import plan_orbit
from breve.inspection import load_target
from breve.kernels import ensure_warm
from breve.metrics import Scorecard, compute_scorecard
from breve.model import robot_from_spec
from breve.runlog import RunWriter, open_run, provenance
from breve.sim.interrupt import SignalStop, raise_if_sigint_swallowed
from breve.sim.loop import Mission, MissionOutcome, controller_record, plant_record, prepare, simulate
from breve.sim.preflight import PreflightWarning, preflight
from breve.spec import MissionSpec, dump_spec, load_spec, spec_hash


@dataclass(frozen=True)
class RunResult:
    """What :func:`run` returns.

    Attributes:
        run_dir: the run directory (see :mod:`breve.runlog` for its layout).
        status: ``complete``, ``diverged`` or ``interrupted`` (a signal stopped the loop; the
            scorecard covers the steps run).
        scorecard: the scored gates over the operating window.
        outcome: steps run, end time, divergence details.
        wall_time: seconds of wall-clock time the loop took.
        interrupt: for an interrupted run, the manifest's record: ``signal`` (``"SIGINT"``,
            ``"SIGTERM"``), ``signum``, ``step`` (steps run, all published), ``t`` [s] (simulated
            time reached, ``step * dt``), ``received`` (UTC time of the signal); else None.
        resumed_at: for a resumed run (:func:`resume`), the step it continued from (the loop
            flew ``outcome.n_steps - resumed_at`` steps in ``wall_time``); else None.
    """

    run_dir: Path
    status: str
    scorecard: Scorecard
    outcome: MissionOutcome
    wall_time: float
    interrupt: dict | None = None
    resumed_at: int | None = None

    @property
    def steps_per_s(self) -> float:
        """Steps the loop flew per second of wall time (a resumed run: those after its checkpoint)."""
        flown = self.outcome.n_steps - (self.resumed_at or 0)
        return flown / max(self.wall_time, 1e-9)

    @property
    def exit_code(self) -> int | None:
        """For an interrupted run, the shell's code for its signal (128 + its number: 130 for
        SIGINT, 143 for SIGTERM); else None."""
        return None if self.interrupt is None else 128 + int(self.interrupt.get("signum", signal.SIGINT))

    def interrupt_message(self) -> str | None:
        """One line: ``interrupted by SIGINT at t = 12.3 s (step 410): 410 steps published in DIR``."""
        i = self.interrupt
        if i is None:
            return None
        return (f"interrupted by {i['signal']} at t = {i['t']:.1f} s (step {i['step']}): "
                f"{self.outcome.n_steps} steps published in {self.run_dir}")

    def raise_if_interrupted(self) -> None:
        """Raise :class:`~breve.errors.RunInterrupted` if a signal stopped the run (for callers that
        run missions as part of a larger job and must end with it, whichever the signal)."""
        if self.interrupt is not None:
            raise RunInterrupted(self.interrupt_message(), self.interrupt["signal"], self.exit_code, self)


def _default_run_dir(spec: MissionSpec) -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "-", spec.name).strip("-") or "mission"
    base = Path(spec.logging.out_dir) / f"{slug}-{stamp}"
    path, i = base, 1
    while path.exists():
        i += 1
        path = base.with_name(f"{base.name}-{i}")
    return path


def _inspection_shortfall(spec, target, scorecard, signals: dict, t: np.ndarray, status: str) -> dict | None:
    """Where a complete run whose coverage gate failed fell behind its plan's coverage
    (:func:`breve.inspection.predict.inspection_shortfall`; the plan is rolled out only then,
    about 2 s), or None."""
    if status != "complete" or not spec.inspection.enabled or "coverage_visible" not in signals:
        return None
    gate = next((r for r in scorecard.rows if r.name == "coverage_final"), None)
    if gate is None or gate.passed is not False:
        return None
    from breve.inspection.predict import inspection_shortfall

    return inspection_shortfall(spec, target, t, signals["coverage_visible"], signals.get("z_e_err_deg"))


def run(
    spec: str | Path | dict | MissionSpec,
    out: str | Path | None = None,
    overrides: Iterable[str] | None = None,
    progress: Callable[[float, float], None] | None = None,
    planning: Callable[[str], None] | None = None,
) -> RunResult:
    """Run one mission and write its run directory.

    Everything that can be checked before the loop (spec, robot file, target, integrator name,
    the reachability of the initial camera pose, and ``breve check``'s preflight: a robot that
    starts inside the keep-out distance, a control period of seconds that leaves the mission a
    few commands) is checked before the run directory is created, so bad input leaves nothing
    behind. What ``breve check`` would warn of is warned here, before the loop, as a
    :class:`~breve.sim.preflight.PreflightWarning` each (:func:`breve.sim.preflight.preflight`).

    Args:
        spec: a spec file path, a mapping, or a :class:`MissionSpec`.
        out: run directory to create (must not exist or be empty); default
            ``<logging.out_dir>/<name>-<UTC time>``.
        overrides: ``"dotted.key=value"`` strings applied over the spec.
        progress: called as ``progress(fraction_done, t)`` during the loop.
        planning: called with a line per candidate orbit the plan tries
            (``guidance.orbit.revolutions`` or ``tilt`` ``auto``, :mod:`breve.guidance.plan`).

    Signals: while the loop runs (in the main thread), SIGINT and SIGTERM stop it at the end of the
    current step instead of killing it; every step run is published, the manifest is closed with
    status ``interrupted`` and an ``interrupt`` record (signal, step, simulated time) and
    ``summary.json`` holds the scorecard of the steps run. Then

    * SIGTERM: the :class:`RunResult` is returned with status ``interrupted`` (check it when
      running missions in a loop; :meth:`RunResult.raise_if_interrupted` ends the loop);
    * SIGINT (Ctrl-C): :class:`~breve.errors.RunInterrupted`, a ``KeyboardInterrupt`` carrying
      the result, is raised once the run is closed, so Ctrl-C still stops a script or a
      notebook cell (``breve run`` exits 130 either way, 143 for SIGTERM).

    The previous handlers are restored when the loop ends; a signal ignored by the process
    (``SIG_IGN``) stays ignored, and a run in another thread keeps the process's behaviour. A
    ``KeyboardInterrupt`` from elsewhere while the run directory is open (e.g. a second Ctrl-C as
    it closes) closes it as ``interrupted`` too and propagates unchanged; a signal that lands during
    the last step, too late to stop the loop, is acted on (raised again) once the run is closed.

    Raises:
        SpecError, ModelError: bad input (nothing written).
        RunInterrupted: SIGINT stopped the loop (the run directory is closed, see above).
    """
    spec = load_spec(spec, overrides)
    robot = robot_from_spec(spec.robot)
    if spec.robot.initial_arm is not None and len(spec.robot.initial_arm) != robot.n_arm:
        raise SpecError(f"needs {robot.n_arm} joint angles, got {len(spec.robot.initial_arm)}", key="robot.initial_arm")
    target = load_target(spec.target)
    ensure_warm()  # the compiled kernels' first use after an install: compiled now, saying so (stderr)
    spec, plan = plan_orbit(spec, target, planning)  # auto -> the orbit the prediction needs
    setup = prepare(spec, robot, target)  # unknown damping law, unreachable camera pose, ...
    # breve check's checks: a robot starting inside the keep-out raises; the warnings it would
    # print are warned here (PreflightWarning; `breve run` prints them as `warning: ...` lines).
    found = preflight(spec, setup, robot, target)
    if plan is not None and not plan.passes:
        found.append(plan.line())  # no count passes: say so, and what to change (the manifest has the plan)
    for text in found:
        warnings.warn(text, PreflightWarning, stacklevel=3)  # the caller of breve.run
    damping_law = setup.damping_law

    run_dir = Path(out) if out is not None else _default_run_dir(spec)
    manifest = {
        "provenance": provenance(),
        "name": spec.name,
        "seed": spec.simulation.seed,
        "dt": spec.controller.dt,
        "controller": controller_record(spec, setup, robot),
        "plant": plant_record(spec, setup.plant),
        "integrator": damping_law.name,
        "robot": robot.name,
        "target": target.record(),
        "plan": None if plan is None else plan.record(),
        "visibility": None if setup.coverage is None or setup.coverage.visibility is None
        else setup.coverage.visibility.record(),
        "spec_sha256": spec_hash(spec),
    }
    mission = Mission(spec, robot, setup)
    raise_if_sigint_swallowed()  # a Ctrl-C during start-up that a library caught: nothing written
    writer = RunWriter(run_dir, spec.model_dump(mode="json"), manifest, spec.logging.segment_steps,
                       spec_yaml=dump_spec(spec), checkpoint=mission.checkpoint)
    return _fly(spec, robot, target, mission, writer, {}, progress)


def _fly(spec, robot, target, mission: Mission, writer: RunWriter, kept: dict[str, list],
         progress: Callable[[float, float], None] | None) -> RunResult:
    """Fly ``mission`` into the open ``writer`` (a new run, or one reopened to resume) and close
    it with its summary; ``kept`` holds the gate signals of the steps already logged (a resume)."""
    start = mission.k   # 0, or the checkpoint's step when resumed
    gate_signals = {g.signal for g in spec.scored_gates} | {"t"}
    for name in gate_signals:
        kept.setdefault(name, [])
    run_dir = writer.run_dir
    with writer:

        def sink(record: dict) -> None:
            writer.append(record)
            for name, values in kept.items():
                if name in record:
                    values.append(record[name])

        stopper = SignalStop()
        t0 = time.perf_counter()
        with stopper:   # only while the loop runs: SIGINT/SIGTERM end it after the current step
            outcome = simulate(spec, robot, target, sink=sink, progress=progress, mission=mission,
                               stop=stopper.requested)
        wall = time.perf_counter() - t0
        signals = {name: np.asarray(v) for name, v in kept.items() if v}
        t = signals.pop("t", np.zeros(0))
        # The true loop's multipliers at the start, on a setup of its own (breve check's number,
        # whatever this one flew; kept per process by content), taken once the loop is over.
        from breve.diagnostics.start_record import start_period_map_record   # the diagnostics: only at the end

        pmap_record = None if outcome.status == "interrupted" else start_period_map_record(spec, robot, target)
        scorecard = compute_scorecard(signals, t, spec.scored_gates, spec.metrics.window_start,
                                      notes={"dt_mu_max": dt_mu_max_note(spec.controller, pmap_record)})
        shortfall = _inspection_shortfall(spec, target, scorecard, signals, t, outcome.status)
        summary = {
            "status": outcome.status,
            "n_steps": outcome.n_steps,
            "t_end": outcome.t_end,
            "wall_time_s": wall,
            "steps_per_s": (outcome.n_steps - start) / wall if wall > 0 else None,
            "stability_warned": outcome.stability_warned,
            "period_map": pmap_record,
            "scorecard": scorecard.to_json(),
        }
        if shortfall is not None:
            summary["inspection_shortfall"] = shortfall
        error = outcome.divergence.as_dict() if outcome.divergence else None
        interrupt = None
        if outcome.status == "interrupted":
            interrupt = {"signal": stopper.name, "signum": stopper.signum, "step": outcome.n_steps,
                         "t": outcome.t_end, "received": stopper.received}
            summary["interrupt"] = interrupt
        writer.close(outcome.status, summary=summary, error=error, interrupt=interrupt)
    result = RunResult(run_dir, outcome.status, scorecard, outcome, wall, interrupt, start or None)
    if interrupt is None:
        stopper.redeliver()   # a signal during the last step: the run is closed, now act on it
    elif stopper.signum == signal.SIGINT:
        result.raise_if_interrupted()
    return result


def resume(run_dir: str | Path, force: bool = False,
           progress: Callable[[float, float], None] | None = None) -> RunResult:
    """Continue a killed, interrupted or disk-full run from its last verified checkpoint.

    The run's own resolved spec is flown again from the mission state stored beside its last
    intact segment (:mod:`breve.sim.state`): the segments after it are dropped, the mission is
    restored and the loop goes on writing into the same run directory, so that the finished log
    is bit-identical to a run that was never stopped (on the same machine and code). The
    manifest's ``resumed`` list records each resume (the step it resumed at, when, the status it
    resumed from, and under ``force`` what differed); ``summary.json`` scores the whole log.

    Args:
        run_dir: the run directory to continue.
        force: resume even when the code version or the machine's fingerprint differ (the log is
            then not bit-identical to an uninterrupted run); what differs is recorded.
        progress: as for :func:`run`.

    Raises:
        ResumeError: the run is complete or diverged, has no intact checkpoint, or its spec,
            code version or machine differ (named; the spec is never overridden by ``force``).
        RunLogError: the run directory is unreadable.
    """
    from breve.sim.resume import checkpoint_of, resume_differences

    run_dir = Path(run_dir)
    reader = open_run(run_dir)
    status = reader.status
    if status == "complete":
        raise ResumeError(f"{run_dir}: the run is complete; there is nothing to resume")
    if status == "diverged":
        raise ResumeError(f"{run_dir}: the run diverged at step {reader.n_steps}; resuming it would diverge "
                          "again. Change the spec and run it anew")
    spec = load_spec(reader.spec)
    spec_differs, differences = resume_differences(reader.manifest, spec)
    if spec_differs:
        raise ResumeError(f"{run_dir}: {spec_differs}; a resume flies the spec the run was started with")
    if differences and not force:
        raise ResumeError(f"{run_dir}: " + "; ".join(differences) + ". A resume here would not be bit-identical "
                          "to the uninterrupted run: resume on the machine and code that started it, or pass "
                          "--force to resume anyway (recorded in the manifest)")
    keep, state = checkpoint_of(reader)
    robot = robot_from_spec(spec.robot)
    target = load_target(spec.target)
    ensure_warm()
    setup = prepare(spec, robot, target)
    mission = Mission(spec, robot, setup)
    try:
        mission.restore(state)
    except ValueError as exc:
        raise ResumeError(f"{run_dir}: the checkpoint does not fit this mission ({exc}); run it anew") from None
    n = state.step
    gate_signals = {g.signal for g in spec.scored_gates} | {"t"}
    kept = {name: list(reader.signal(name)[:n]) for name in gate_signals if name in reader.signals()}
    resumed = {"step": n, "t": n * spec.controller.dt, "at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
               "from_status": status, "forced": list(differences)}
    raise_if_sigint_swallowed()
    writer = RunWriter.reopen(run_dir, keep, resumed, checkpoint=mission.checkpoint)
    return _fly(spec, robot, target, mission, writer, kept, progress)
