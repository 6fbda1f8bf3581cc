"""The Python entry point: ``breve.run(spec)`` runs one mission into a run directory."""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from breve.errors import SpecError
from breve.inspection import load_target
from breve.metrics import Scorecard, compute_scorecard
from breve.model import load_robot
from breve.runlog import RunWriter, provenance
from breve.sim.loop import MissionOutcome, controller_record, plant_record, prepare, simulate
from breve.spec import MissionSpec, dump_spec, load_spec, spec_hash


@dataclass(frozen=True)
class RunResult:
    """What :func:`run` returns.

    Attributes:
        run_dir: the run directory (see :mod:`breve.runlog` for its layout).
        status: ``complete`` or ``diverged``.
        scorecard: the scored gates over the operating window.
        outcome: steps run, end time, divergence details.
        wall_time: seconds of wall-clock time the loop took.
    """

    run_dir: Path
    status: str
    scorecard: Scorecard
    outcome: MissionOutcome
    wall_time: float


def _default_run_dir(spec: MissionSpec) -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "-", spec.name).strip("-") or "mission"
    base = Path(spec.logging.out_dir) / f"{slug}-{stamp}"
    path, i = base, 1
    while path.exists():
        i += 1
        path = base.with_name(f"{base.name}-{i}")
    return path


def run(
    spec: str | Path | dict | MissionSpec,
    out: str | Path | None = None,
    overrides: Iterable[str] | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> RunResult:
    """Run one mission and write its run directory.

    Everything that can be checked before the loop (spec, robot file, target, integrator name,
    the reachability of the initial camera pose) is checked before the run directory is
    created, so bad input leaves nothing behind.

    Args:
        spec: a spec file path, a mapping, or a :class:`MissionSpec`.
        out: run directory to create (must not exist or be empty); default
            ``<logging.out_dir>/<name>-<UTC time>``.
        overrides: ``"dotted.key=value"`` strings applied over the spec.
        progress: called as ``progress(fraction_done, t)`` during the loop.

    Raises:
        SpecError, ModelError: bad input (nothing written).
    """
    spec = load_spec(spec, overrides)
    robot = load_robot(
        spec.robot.model,
        bus_frame=spec.robot.bus_frame,
        ee_frame=spec.robot.ee_frame,
        camera_frame=spec.robot.camera_frame,
    )
    if spec.robot.initial_arm is not None and len(spec.robot.initial_arm) != robot.n_arm:
        raise SpecError(f"needs {robot.n_arm} joint angles, got {len(spec.robot.initial_arm)}", key="robot.initial_arm")
    target = load_target(spec.target)
    setup = prepare(spec, robot, target)  # unknown integrator, unreachable camera pose, ...
    integrator = setup.integrator

    run_dir = Path(out) if out is not None else _default_run_dir(spec)
    manifest = {
        "provenance": provenance(),
        "name": spec.name,
        "seed": spec.simulation.seed,
        "dt": spec.controller.dt,
        "controller": controller_record(spec, setup, robot),
        "plant": plant_record(spec, setup.plant),
        "integrator": integrator.name,
        "robot": robot.name,
        "spec_sha256": spec_hash(spec),
    }
    gate_signals = {g.signal for g in spec.metrics.gates} | {"t"}
    kept: dict[str, list] = {name: [] for name in gate_signals}

    with RunWriter(run_dir, spec.model_dump(mode="json"), manifest, spec.logging.segment_steps,
                   spec_yaml=dump_spec(spec)) as writer:

        def sink(record: dict) -> None:
            writer.append(record)
            for name, values in kept.items():
                if name in record:
                    values.append(record[name])

        t0 = time.perf_counter()
        outcome = simulate(spec, robot, target, sink=sink, progress=progress, setup=setup)
        wall = time.perf_counter() - t0
        signals = {name: np.asarray(v) for name, v in kept.items() if v}
        t = signals.pop("t", np.zeros(0))
        scorecard = compute_scorecard(signals, t, spec.metrics.gates, spec.metrics.window_start)
        summary = {
            "status": outcome.status,
            "n_steps": outcome.n_steps,
            "t_end": outcome.t_end,
            "wall_time_s": wall,
            "steps_per_s": outcome.n_steps / wall if wall > 0 else None,
            "stability_warned": outcome.stability_warned,
            "scorecard": scorecard.to_json(),
        }
        error = outcome.divergence.as_dict() if outcome.divergence else None
        writer.close(outcome.status, summary=summary, error=error)
    return RunResult(run_dir, outcome.status, scorecard, outcome, wall)
