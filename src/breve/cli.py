"""The ``breve`` command line. Thin: each command calls one importable, tested function."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass

import typer
from typer.core import TyperArgument, TyperCommand, TyperGroup, TyperOption

from breve.errors import BreveError


class _PlainArgument(TyperArgument):
    """An argument shown by its name in capitals (``SPEC``, ``[SOURCE]`` when optional), not as
    ``{spec} <str>``."""

    def display_type_rich(self, ctx) -> str | None:
        return None

    def _usage_display_name(self) -> str:
        name = self.display_name_raw + ("..." if self.nargs != 1 else "")
        return name if self.required else f"[{name}]"


class _PlainOption(TyperOption):
    """A flag shown as a bare switch (``--json``), not ``--json <bool>``; a valued option shows its
    metavar (``--out DIR``)."""

    def display_type_rich(self, ctx) -> str | None:
        return None if self.is_flag else super().display_type_rich(ctx)


def _plain(param):
    if type(param) is TyperArgument:
        param.__class__ = _PlainArgument
        if param.metavar is None:
            param.metavar = param.name.upper()
    elif type(param) is TyperOption:
        param.__class__ = _PlainOption
    return param


class _HelpMixin:
    """Help in the conventions of git/docker: switches without a type, arguments by name."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        for param in self.params:
            _plain(param)

    def get_help_option(self, ctx):
        option = super().get_help_option(ctx)
        return option if option is None else _plain(option)


class _Command(_HelpMixin, TyperCommand):
    pass


class _Group(_HelpMixin, TyperGroup):
    pass


#: ``-h`` is ``--help`` in every command (subcommands inherit the root's context settings).
_HELP = {"help_option_names": ["-h", "--help"]}

app = typer.Typer(
    name="breve",
    help="Free-flying space manipulator inspection in circumcentroidal (breve) coordinates.",
    cls=_Group,
    context_settings=_HELP,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@dataclass(frozen=True)
class Conditioning:
    """Conditioning of a configuration (all at zero velocity).

    Attributes:
        s_min_G: smallest singular value of Gamma.
        s_min_J: smallest singular value of the circumcentroidal EE Jacobian J_e.
        cond_G: 2-norm condition number of Gamma.
        M_breve_eig: (nb,) eigenvalues of M_breve, ascending [kg m^2 / kg mixed units].
    """

    s_min_G: float
    s_min_J: float
    cond_G: float
    M_breve_eig: np.ndarray  # noqa: F821 (numpy is imported where it is used: breve --help stays light)

    def as_dict(self) -> dict:
        return {
            "s_min_G": self.s_min_G,
            "s_min_J": self.s_min_J,
            "cond_G": self.cond_G,
            "M_breve_eig_min": float(self.M_breve_eig[0]),
            "M_breve_eig_max": float(self.M_breve_eig[-1]),
        }


#: Below this s_min(Gamma) ``breve robot`` calls the nominal configuration singular (the
#: conditioning ramp's default ``low``: the controller derates its gains to the floor there).
SINGULAR_S_MIN = 0.01


def nominal_conditioning(robot) -> Conditioning:
    """Conditioning of ``robot.q_nominal``."""
    import numpy as np

    from breve.dynamics import circumcentroidal

    d = circumcentroidal(robot, robot.q_nominal, np.zeros(robot.nv))
    s = np.linalg.svd(d.Gamma, compute_uv=False)
    return Conditioning(d.s_min_G, d.s_min_J, float(s[0] / s[-1]), np.linalg.eigvalsh(d.M_breve))


def robot_report(source: str = "ur3_box", as_json: bool = False, overrides: list[str] | None = None) -> str:
    """Text (or JSON) summary of a robot and the conditioning of its nominal configuration;
    ``overrides`` set ``robot.*`` keys (``robot.lock_joints``, the frames) as in a mission spec."""
    import numpy as np

    from breve.model import robot_from_spec
    from breve.spec import load_spec

    from breve.hardware.layout import bus_hardware, hardware_lines

    mission = load_spec({}, [f"robot.model={source}", *(overrides or [])])
    robot = robot_from_spec(mission.robot)
    hw = bus_hardware(mission.bus)   # shown when --set bus.thrusters=... bus.wheels=... gives it
    cond = nominal_conditioning(robot)
    if as_json:
        return json.dumps(
            {
                "name": robot.name,
                "source": str(robot.source),
                "nq": robot.nq,
                "nv": robot.nv,
                "mass": robot.mass,
                "frames": {"bus": robot.bus_frame, "ee": robot.ee_frame, "camera": robot.camera_frame},
                "q_nominal": robot.q_nominal.tolist(),
                # Per arm joint: effort [N m], speed [rad/s] (null: the file gives none), range [rad].
                "joints": [
                    {"name": name, "effort": float(robot.effort_limit[i]),
                     "speed": float(robot.velocity_limit[i]) if np.isfinite(robot.velocity_limit[i]) else None,
                     "range": [float(robot.lower_limit[i]), float(robot.upper_limit[i])]}
                    for i, name in enumerate(robot.arm_joint_names)
                ],
                "conditioning": cond.as_dict(),
                **({} if hw is None else {"bus_hardware": hw.rows()}),
            },
            indent=2,
        )
    arm = ", ".join(f"{x:+.4f}" for x in robot.q_nominal[7:])
    lines = [
        robot.summary(),
        f"  nominal arm angles [rad]: [{arm}]",
        "  conditioning at the nominal configuration:",
        f"    s_min(Gamma) = {cond.s_min_G:.5f}   s_min(J_e) = {cond.s_min_J:.5f}   cond(Gamma) = {cond.cond_G:.1f}",
        f"    eig(M_breve) in [{cond.M_breve_eig[0]:.4g}, {cond.M_breve_eig[-1]:.4g}]",
    ]
    if hw is not None:
        lines += ["  " + line for line in hardware_lines(hw, mission.bus.propellant_mass)]
    if cond.s_min_G < SINGULAR_S_MIN:
        lines.append(f"  warning: the nominal configuration is singular (s_min(Gamma) = {cond.s_min_G:.2g} < "
                     f"{SINGULAR_S_MIN:g}, cond(Gamma) = {cond.cond_G:.2g}): M_breve is not meaningful there; "
                     "give the robot nominal arm angles (load_robot(..., nominal_arm=...)) away from singularity")
    return "\n".join(lines)


@app.command("robot", cls=_Command)
def robot_cmd(
    source: str = typer.Argument("ur3_box", metavar="NAME|PATH",
                                 help="Shipped robot name (ur3_box, ur3_7_box, ur5_box, ur10_box, xarm7_box) or URDF/MJCF path."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of text."),
    overrides: list[str] = typer.Option(None, "--set", metavar="KEY=VALUE",
                                        help="Set a robot key, e.g. --set 'robot.lock_joints={jointGripper: 0}', "
                                             "or the bus hardware to show, --set bus.thrusters=reference "
                                             "--set bus.wheels=reference (repeatable)."),
) -> None:
    """Load a robot, print its summary and the conditioning of its nominal configuration."""
    typer.echo(robot_report(source, as_json, overrides))


def target_report(mesh: str, overrides: list[str] | None = None, spec: str | None = None,
                  as_json: bool = False) -> str:
    """Text (or JSON) of :func:`breve.inspection.describe.describe_target`."""
    from breve.inspection.describe import describe_target, target_text

    d = describe_target(mesh, overrides, spec, report=lambda line: typer.echo(line, err=True))
    return json.dumps(d, indent=2) if as_json else target_text(d)


@app.command("target", cls=_Command)
def target_cmd(
    mesh: str = typer.Argument(..., metavar="FILE", help="Mesh file (STL, OBJ, PLY, GLB/glTF), or satellite / sphere."),
    overrides: list[str] = typer.Option(None, "--set", metavar="KEY=VALUE",
                                        help="Override a spec key, e.g. --set target.size=3.5 (repeatable)."),
    spec: str = typer.Option(None, "--spec", metavar="SPEC", help="Mission spec to plan with (default: the defaults)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of text."),
) -> None:
    """Describe a target as a mission would fly it: size, repairs, area, orbit, keep-out, orbit time."""
    typer.echo(target_report(mesh, overrides, spec, as_json))


EXIT_OK, EXIT_GATES, EXIT_BAD_INPUT, EXIT_DIVERGED = 0, 1, 2, 3


def run_command(spec: str | None, overrides: list[str] | None = None, out: str | None = None, as_json: bool = False,
                strict: bool = False, show_progress: bool = True, resume: str | None = None,
                force: bool = False) -> int:
    """``breve run``: run a mission (or with ``resume``, continue a run directory from its last
    checkpoint: :func:`breve.resume`), print its scorecard; returns the exit code.

    0 on a completed run whatever the gates say (1 with ``strict`` when a gate fails), 2 on bad
    input (raised as BreveError to :func:`main`), 3 when the run diverged, 130 (SIGINT, Ctrl-C)
    or 143 (SIGTERM) when a signal stopped it: the run is closed as ``interrupted`` with every
    step published, and one line on stderr says where (``--json`` still prints the JSON).
    """
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    import breve
    from breve.errors import RunInterrupted

    err = Console(stderr=True)
    if (spec is None) == (resume is None):
        raise BreveError("breve run takes a spec to run, or --resume RUN_DIR to continue a run (not both)")
    if resume is not None and (overrides or out):
        raise BreveError("--resume continues a run with the spec and directory it was started with: "
                         "drop --set and --out")
    if force and resume is None:
        raise BreveError("--force goes with --resume")

    def launch(progress=None, planning=None):
        if resume is not None:
            return breve.resume(resume, force=force, progress=progress)
        return breve.run(spec, out=out, overrides=overrides, progress=progress, planning=planning)

    try:
        if show_progress and not as_json:
            columns = (TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.percentage:>5.1f}%"),
                       TextColumn("t = {task.fields[t]:7.1f} s"), TimeElapsedColumn(), TimeRemainingColumn())
            bar = Progress(*columns, console=err, transient=False)
            task = None

            def tick(f: float, t: float) -> None:
                # The bar starts with the loop's first report: bad input, the preflight's warnings
                # and the kernels' compile line come before it, not under a "mission 0.0%".
                nonlocal task
                if task is None:
                    bar.start()
                    task = bar.add_task("mission", total=1.0, t=0.0)
                bar.update(task, completed=f, t=t)

            try:
                result = launch(tick, lambda line: err.print(line, highlight=False))
                if task is not None:
                    bar.update(task, completed=1.0)
            finally:
                if task is not None:   # Progress.stop prints a newline even when never started
                    bar.stop()
        else:
            result = launch()
    except RunInterrupted as exc:   # SIGINT: breve.run closed the run, then raised
        if exc.result is None:
            typer.echo(str(exc), err=True)
            return exc.exit_code
        result = exc.result
    if result.status == "interrupted":
        if as_json:
            typer.echo(json.dumps({"run_dir": str(result.run_dir), "status": result.status,
                                   "n_steps": result.outcome.n_steps, "interrupt": result.interrupt,
                                   "scorecard": result.scorecard.to_json()}, indent=2))
        typer.echo(result.interrupt_message(), err=True)   # one line: rich would wrap a long path
        return result.exit_code
    card = result.scorecard
    if as_json:
        typer.echo(json.dumps({"run_dir": str(result.run_dir), "status": result.status,
                               "n_steps": result.outcome.n_steps, "scorecard": card.to_json()}, indent=2))
    else:
        Console().print(card.to_table())
        typer.echo(f"run directory: {result.run_dir}")
        resumed = "" if result.resumed_at is None else f" (resumed at step {result.resumed_at})"
        typer.echo(f"status: {result.status}, {result.outcome.n_steps} steps{resumed}, "
                   f"{result.steps_per_s:.0f} steps/s")
        note = _damping_note(result.run_dir)
        if note:
            err.print(f"[yellow]note:[/yellow] {note}", highlight=False)
        from breve.runlog import open_run

        reader = open_run(result.run_dir)
        plan = reader.manifest.get("plan")
        if plan:
            from breve.guidance.plan import plan_text

            err.print(f"[yellow]note:[/yellow] {plan_text(plan)}", highlight=False)
        pmap = (reader.summary or {}).get("period_map")
        if pmap:
            from breve.diagnostics.period_map import period_map_record_text

            err.print(f"[yellow]note:[/yellow] {period_map_record_text(pmap)}", highlight=False)
        short = (reader.summary or {}).get("inspection_shortfall")
        if short:
            from breve.inspection.predict import shortfall_line

            err.print(f"[yellow]warning:[/yellow] {shortfall_line(short)}", highlight=False)
    if result.status == "diverged":
        err.print(f"[red]diverged:[/red] {result.outcome.divergence.as_dict()['message']}")
        return EXIT_DIVERGED
    if strict and not card.passed:
        return EXIT_GATES
    return EXIT_OK


def _damping_note(run_dir) -> str | None:
    """The digital controller's effective-damping line from a run's manifest (or None)."""
    from breve.control.digital import DampingMode, damping_summary
    from breve.runlog import open_run

    record = open_run(run_dir).manifest.get("controller") or {}
    fields = ("mu", "mu_effective", "rho", "bus_share")
    modes = [DampingMode(**{k: m[k] for k in fields}) for m in record.get("effective_damping", [])]
    return damping_summary(modes, record.get("damping", "?"), record.get("dt", float("nan")))


def check_command(spec: str, overrides: list[str] | None = None, quiet: bool = False,
                  allow_unstable: bool = False) -> int:
    """``breve check``: validate a spec completely (robot, target, damping law, plant, initial pose)
    without running it, print the resolved spec as YAML, and warn (exit 0) where the outcome is
    predictable: explicit damping past ``dt mu = 2``, no scored step, an orbit longer than the
    duration, a likely unit slip (:mod:`breve.sim.preflight`), a loop whose closed-loop period map
    at the start has a multiplier outside the unit circle (:mod:`breve.diagnostics.period_map`);
    and print the coverage the plan predicts (:mod:`breve.inspection.predict`) and the period
    map's spectral radius. A robot that starts inside the
    keep-out distance is an error (exit 2), as in ``breve run``, which warns the same lines. A spec
    whose true loop is unstable (the period map's radius past 1 by more than
    :data:`~breve.diagnostics.period_map.MARGINAL` at the start or along the path) fails: exit 1, unless ``allow_unstable`` (the ripple demonstrations fly such loops on
    purpose; ``breve run`` flies them and warns)."""
    from breve.inspection import load_target
    from breve.model import robot_from_spec
    from breve.sim.loop import prepare
    from breve.spec import dump_spec, load_spec, spec_hash

    resolved = load_spec(spec, overrides)
    robot = robot_from_spec(resolved.robot)
    target = load_target(resolved.target)
    from breve.kernels import ensure_warm

    ensure_warm()   # the period maps fly the loop's kernels: compiled now where they are cold
    from breve.guidance.plan import plan_orbit

    resolved, plan = plan_orbit(resolved, target, lambda line: typer.echo(f"# {line}", err=True))
    setup = prepare(resolved, robot, target)
    from breve.sim.preflight import preflight

    found = preflight(resolved, setup, robot, target)  # raises what breve run would refuse
    if plan is not None and not plan.passes:
        found.append(plan.line())
    from breve.diagnostics.period_map import path_period_maps, period_map_line, start_period_map, unstable, untaken

    pmap, why = untaken(start_period_map, resolved, setup, robot)  # the true loop's multipliers at the start
    pmap_unstable = pmap is not None and unstable(pmap.radius) and not pmap.outside_limits
    if pmap_unstable:
        found.append(period_map_line(pmap))
    along, why_along = untaken(path_period_maps, resolved, setup, robot)  # ... and along the planned path
    along_unstable = along is not None and unstable(along.radius[along.worst])
    if along_unstable:
        found.append(along.line())
    for reason in dict.fromkeys(r for r in (why, why_along) if r):
        found.append(f"the closed-loop period map could not be taken: {reason}")
    if not quiet:
        typer.echo(dump_spec(resolved), nl=False)
    for text in found:  # valid, but predictably bad (breve run warns the same lines)
        typer.echo(f"warning: {text}", err=True)
    if plan is not None and plan.passes:
        typer.echo(f"# {plan.line()}", err=True)
    if pmap is not None and not pmap_unstable:
        typer.echo(f"# {period_map_line(pmap)}", err=True)
    if along is not None and not along_unstable:
        typer.echo(f"# {along.line()}", err=True)
    if setup.controller.allocator is not None:
        from breve.hardware.layout import hardware_lines

        for line in hardware_lines(setup.controller.allocator.hw, resolved.bus.propellant_mass):
            typer.echo(f"# {line}", err=True)
    if resolved.inspection.enabled:
        from breve.inspection.predict import predict_coverage

        pred = plan.prediction if plan is not None else predict_coverage(resolved, target)
        typer.echo(f"# {pred.line()}", err=True)
    typer.echo(f"# ok: {resolved.name}, robot {robot.name} (n = {robot.n_arm}), controller {resolved.controller.damping} damping at "
        f"{resolved.controller.dt:g} s, plant {setup.plant.name}"
        f"{' ' + setup.plant.backend if setup.plant.backend else ''}, "
        f"path {setup.guidance.length:.1f} m, spec sha256 {spec_hash(resolved)[:12]}", err=True)
    if (pmap_unstable or along_unstable) and not allow_unstable:
        typer.echo("error: the loop as flown is unstable (the closed-loop period map above): lower the rates "
                   "(controller.gains: auto, breve tune) or the control period; --allow-unstable checks it "
                   "anyway", err=True)
        return EXIT_GATES
    return EXIT_OK


@app.command("check", cls=_Command)
def check_cmd(
    spec: str = typer.Argument(..., help="Mission spec YAML."),
    set_: list[str] = typer.Option(None, "--set", metavar="KEY=VALUE",
                              help="Override a key, e.g. --set controller.dt=0.01 (repeatable)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Only validate; do not print the resolved spec."),
    allow_unstable: bool = typer.Option(False, "--allow-unstable",
                                        help="Exit 0 even when the closed-loop period map says the loop is unstable."),
) -> None:
    """Validate a spec without running it (robot, target, damping law, plant, initial pose); print it resolved.
    Exit 1 when the loop as flown is unstable (closed-loop period map), 2 on bad input."""
    code = check_command(spec, set_ or None, quiet, allow_unstable)
    if code:
        raise typer.Exit(code)


def tune_command(spec: str, overrides: list[str] | None = None, write: str | None = None) -> int:
    """``breve tune``: the gains ``controller.gains: auto`` gives the spec's robot at its control
    period (:func:`breve.control.tune_report.tune_report`: per task the asked rate, the rate
    flown, per period and on the true loop; the period map along the path; the actuator demand
    under the nominal pose errors; for a spec at its own diagonal gains, their damping rates on
    this robot). ``write``: the spec with ``controller.gains: auto`` and the flown rates, as YAML.
    Exit 0 when every rate is delivered within 10 %, the true loop is stable along the path and no
    actuator saturates under the nominal errors; 1 otherwise."""
    from breve.control.tune_report import tune_report
    from breve.inspection import load_target
    from breve.model import robot_from_spec
    from breve.spec import load_spec

    from breve.kernels import ensure_warm

    given = load_spec(spec, overrides)
    robot, target = robot_from_spec(given.robot), load_target(given.target)
    ensure_warm()   # the tuning flies the loop's kernels: compiled now where they are cold
    report = tune_report(given, robot, target)
    lines = list(report.lines)
    if write:
        lines.append(f"wrote {report.write(write)}")
    typer.echo("\n".join(lines))
    return EXIT_OK if report.passed else EXIT_GATES


@app.command("tune", cls=_Command)
def tune_cmd(
    spec: str = typer.Argument(..., help="Mission spec YAML."),
    set_: list[str] = typer.Option(None, "--set", metavar="KEY=VALUE",
                              help="Override a key, e.g. --set controller.rates.bus=10 (repeatable)."),
    write: str = typer.Option(None, "--write", metavar="FILE", help="Write the spec with the automatic gains here."),
) -> None:
    """Gains for the robot and the rate (controller.gains: auto): asked, flown and delivered rates per task."""
    code = tune_command(spec, set_ or None, write)
    if code:
        raise typer.Exit(code)


@app.command("run", cls=_Command)
def run_cmd(
    spec: str = typer.Argument(None, help="Mission spec YAML (e.g. specs/inspection.yaml); not with --resume."),
    set_: list[str] = typer.Option(None, "--set", metavar="KEY=VALUE",
                              help="Override a key, e.g. --set controller.dt=0.01 (repeatable)."),
    out: str = typer.Option(None, "--out", metavar="DIR",
                            help="Run directory to create (default: a new <logging.out_dir>/<name>-<UTC time>; "
                                 "logging.out_dir defaults to runs)."),
    as_json: bool = typer.Option(False, "--json", help="Print the scorecard as JSON on stdout."),
    strict: bool = typer.Option(False, "--strict", help="Exit 1 when a gate fails."),
    no_progress: bool = typer.Option(False, "--no-progress", help="No progress bar."),
    resume: str = typer.Option(None, "--resume", metavar="RUN_DIR",
                               help="Continue a killed, interrupted or disk-full run from its last checkpoint "
                                    "(bit-identical to a run never stopped, on the same machine and code)."),
    force: bool = typer.Option(False, "--force", help="With --resume: resume even if the code or the machine "
                                                      "differ (recorded in the manifest)."),
) -> None:
    """Run a mission: write a run directory and print its scorecard (or --resume one)."""
    code = run_command(spec, set_ or None, out, as_json, strict, not no_progress, resume, force)
    if code:
        raise typer.Exit(code)


def diagnose_command(run_dir: str, window: str | None = None, signal: str = "v_breve", as_json: bool = False,
                     causal: bool = False, show_progress: bool = True) -> int:
    """``breve diagnose``: print the seed's evidence table for a run (and the causal test).

    On stderr: the kernels' cold-start line when this diagnosis has to compile them (as ``breve
    run`` says it), and with ``causal`` one line as each rerun starts (unless ``show_progress`` is
    False).
    """
    from rich.console import Console
    from rich.table import Table

    from breve import diagnostics
    from breve.kernels import ensure_warm

    win = diagnostics.parse_window(window)
    ensure_warm()   # the diagnosis rebuilds the dynamics with the compiled kernels
    if causal:
        progress = _rerun_lines() if show_progress else None
        res = diagnostics.causal(run_dir, win, signal, progress=progress)
        if as_json:
            typer.echo(json.dumps({"diagnosis": res.original.to_json(), "causal": res.to_json()}, indent=2))
            return EXIT_OK
        typer.echo(res.original.render())
        o = res.original
        t = Table(title=f"causal test: {o.signal} jumps projected on the original's jump direction "
                        f"{res.direction_index}, t in [{o.window[0]:.2f}, {o.window[1]:.2f}] s")
        for col in ("experiment", "what changed", "map radius", "lag-1", "jump RMS (vs original)", "verdict",
                    "what it shows"):
            t.add_column(col, justify="right" if col in ("map radius", "lag-1", "jump RMS (vs original)") else "left")
        for row in res.rows():
            t.add_row(*row)
        Console(width=max(Console().width, 150)).print(t)
        typer.echo(f"conclusion: {res.conclusion}")
        for e in res.experiments:
            if e.run_dir is not None:
                typer.echo(f"  {e.label}: {e.run_dir}{' (reused)' if e.reused else ''}")
        return EXIT_OK
    d = diagnostics.diagnose(run_dir, win, signal)
    typer.echo(json.dumps(d.to_json(), indent=2) if as_json else d.render())
    return EXIT_OK


def _rerun_lines():
    """``progress(done, total, name)`` for :func:`breve.diagnostics.causal`: one stderr line as
    each rerun starts (``causal rerun 2/4: implicit_damping``; its run's own progress is not
    shown), then one with the reruns' wall time. Lines, not a live bar: they read the same in a
    terminal, a pipe or a CI log."""
    import time

    started: set[int] = set()
    t0 = time.perf_counter()

    def progress(done: float, total: int, name: str) -> None:
        k = int(done)
        if name == "done":
            typer.echo(f"causal reruns: {total} in {time.perf_counter() - t0:.1f} s", err=True)
        elif done == k and k not in started:
            started.add(k)
            typer.echo(f"causal rerun {k + 1}/{total}: {name}", err=True)

    return progress


@app.command("diagnose", cls=_Command)
def diagnose_cmd(
    run_dir: str = typer.Argument(..., help="A run directory written by `breve run`."),
    window: str = typer.Option(None, "--window", metavar="T0:T1",
                               help="Time window in seconds inside the run, either side may be empty "
                                    "(default: the later half of the scored window)."),
    signal: str = typer.Option("v_breve", "--signal", metavar="NAME", help="Signal to analyse: v_breve or omega_b."),
    as_json: bool = typer.Option(False, "--json", help="Print the diagnosis as JSON."),
    causal: bool = typer.Option(False, "--causal", help="Also rerun the spec in the experiments that separate the "
                                "causes (a faster rate, implicit damping, half the plant step, the multibody "
                                "plant, no delay, no pulse modulation) and compare."),
    no_progress: bool = typer.Option(False, "--no-progress", help="No line per causal rerun on stderr."),
) -> None:
    """Diagnose a run's ripple: the sampled law at its rate, the plant's integration, the thrusters' pulses, or none? (the seed's evidence)"""
    code = diagnose_command(run_dir, window, signal, as_json, causal, not no_progress)
    if code:
        raise typer.Exit(code)


def default_stability_dir(spec):
    """Where ``breve stability SPEC`` writes without ``--out``: ``<logging.out_dir>/stability/<name>``
    (``runs/stability/<name>`` by default), beside the runs rather than in the current folder."""
    import re
    from pathlib import Path

    slug = re.sub(r"[^A-Za-z0-9_.-]+", "-", spec.name).strip("-.") or "mission"
    return Path(spec.logging.out_dir) / "stability" / slug


def stability_command(source: str, samples: int = 400, seed: int = 0, out: str | None = None,
                      as_json: bool = False) -> int:
    """``breve stability``: dt * mu_max over sampled arm configurations (and along a run), and on
    the multibody plant the closed-loop period map's spectral radius at 24 points along the
    planned path (the loop as flown; ``period_map.png``); for a run directory also at 8 of the run's
    own states, the run re-flown and the map taken with the mission's own step
    (:func:`breve.diagnostics.flown_maps.flown_period_maps`; ``period_map_flown.png``).

    Writes ``dt_mu_max.png``, ``period_map.png`` and ``stability.json`` into ``out``; default ``RUN_DIR/stability`` for
    a run directory, :func:`default_stability_dir` for a spec.
    """
    from pathlib import Path

    from rich.console import Console
    from rich.table import Table

    from breve.diagnostics import stability_map as sm
    from breve.runlog import open_run
    from breve.spec import load_spec

    src = Path(source)
    reader = None
    if src.is_dir():
        reader = open_run(src)
        spec = load_spec(reader.spec)
    else:
        spec = load_spec(src)
    from breve.kernels import ensure_warm

    ensure_warm()   # the dynamics and the period maps: compiled now where they are cold
    sets = [sm.sample_configurations(spec, samples, seed)]
    if reader is not None:
        sets.append(sm.from_run(reader, spec.controller.dt))
    out_dir = Path(out) if out else (src / "stability" if reader is not None else default_stability_dir(spec))
    fig = sm.stability_figure(sets, out_dir / "dt_mu_max.png")
    result = {"spec": spec.name, "dt": spec.controller.dt, "damping": spec.controller.damping,
              "figure": str(fig), "sets": [s.summary() for s in sets]}
    along, why = _path_period_maps_of(spec)  # the true loop's radius along the path (None: reduced plant)
    if along is not None:
        result["period_map_along_path"] = {**along.record(), "figure": str(sm.period_map_figure(
            along, out_dir / "period_map.png"))}
    elif why:
        result["period_map_along_path"] = {"not_taken": why}
    flown = None
    if reader is not None:   # ... and on the run's own states, re-flown (the mission's step itself)
        flown, why_flown = _flown_period_maps_of(reader, spec)
        if flown is not None:
            result["period_map_flown"] = {**flown.record(), "figure": str(sm.flown_period_map_figure(
                flown, out_dir / "period_map_flown.png"))}
        elif why_flown:
            result["period_map_flown"] = {"not_taken": why_flown}
    (out_dir / "stability.json").write_text(json.dumps(result, indent=2) + "\n")
    if as_json:
        typer.echo(json.dumps(result, indent=2))
        return EXIT_OK
    console = Console()
    for s in sets:
        t = Table(title=f"dt * mu_max at dt = {s.dt:g} s over {s.source} (n = {len(s.mu_max)})")
        past = f"frac > {s.limit:g}" if s.explicit else "frac past limit"
        for col in ("s_min_G", "n", "median dt*mu", "max dt*mu", "min dt* [s]", past):
            t.add_column(col, justify="right")
        for row in s.table():
            t.add_row(row["s_min_G"], str(row["n"]), f"{row['dt_mu_max_median']:.3f}", f"{row['dt_mu_max_max']:.3f}",
                      f"{row['critical_dt_min']:.5f}", f"{row['frac_above_limit']:.2f}")
        console.print(t)
        summ = s.summary()
        if s.explicit:
            line = (f"{s.source}: max dt*mu_max {summ['dt_mu_max_max']:.3f}, min dt* {summ['critical_dt_min']:.5f} s, "
                    f"{100 * summ['frac_above_limit']:.1f}% of states past the {s.damping} limit {s.limit:g}")
            if "first_crossing_t" in summ:
                line += f", first crossing at t = {summ['first_crossing_t']:.2f} s"
        else:
            line = (f"{s.source}: max dt*mu_max {summ['dt_mu_max_max']:.3f}; {s.damping} damping has no stability "
                    "limit on its model: past 2 it flies less than a third of the specified damping rate, it does "
                    "not ripple (the true loop's stability is another matter)")
        typer.echo(line)
    if along is not None:
        typer.echo(along.line())
    elif why:
        typer.echo(f"the closed-loop period map could not be taken: {why}")
    if flown is not None:
        typer.echo(flown.line())
    elif (result.get("period_map_flown") or {}).get("not_taken"):
        typer.echo(f"the period map on the flown states could not be taken: {result['period_map_flown']['not_taken']}")
    figures = [str(fig)] + [result[key]["figure"] for key in ("period_map_along_path", "period_map_flown")
                            if "figure" in result.get(key, {})]
    typer.echo(f"figure: {', '.join(figures)}")
    return EXIT_OK


def _path_period_maps_of(spec):
    """(:func:`breve.diagnostics.period_map.path_period_maps` of the spec's mission, why not):
    ``(None, None)`` on the reduced plant, which has no map; ``(None, reason)`` where it cannot be
    taken."""
    from breve.diagnostics.period_map import path_period_maps, untaken
    from breve.inspection import load_target
    from breve.model import robot_from_spec
    from breve.sim.loop import prepare

    from breve.spec import load_spec

    if spec.plant.model == "reduced":
        return None, None
    # the loop needs no coverage map: the mission prepared without it (the path maps take the
    # inward reference's geometry whatever the aim), a few seconds saved on a mesh target
    lean = load_spec(spec.model_dump(mode="json"), ["inspection.enabled=false", "guidance.camera.aim=inward"])
    robot = robot_from_spec(lean.robot)
    setup = prepare(lean, robot, load_target(lean.target))
    return untaken(path_period_maps, lean, setup, robot)


def _flown_period_maps_of(reader, spec):
    """(:func:`breve.diagnostics.flown_maps.flown_period_maps` at
    :data:`~breve.diagnostics.flown_maps.FLOWN_POINTS` evenly spaced periods of the run, why not):
    the run's spec re-flown whole (guidance, coverage, keep-out and noise as they flew), the map
    taken on its own states; ``(None, None)`` on the reduced plant."""
    from breve.diagnostics.flown_maps import FLOWN_POINTS, flown_period_maps
    from breve.diagnostics.period_map import untaken
    from breve.inspection import load_target
    from breve.model import robot_from_spec
    from breve.sim.loop import prepare

    if spec.plant.model == "reduced":
        return None, None
    n = len(reader.signal("t"))
    import numpy as np

    steps = np.unique(np.linspace(1, max(1, n - 2), FLOWN_POINTS).astype(int))
    robot = robot_from_spec(spec.robot)
    setup = prepare(spec, robot, load_target(spec.target))
    return untaken(flown_period_maps, spec, robot, setup, steps, reader)


@app.command("stability", cls=_Command)
def stability_cmd(
    source: str = typer.Argument(..., metavar="SPEC|RUN_DIR",
                                 help="A mission spec YAML, or a run directory (adds the mission's trace and the period map on its re-flown states)."),
    samples: int = typer.Option(400, "--samples", metavar="N", help="Number of sampled arm configurations."),
    seed: int = typer.Option(0, "--seed", metavar="N", help="Seed of the configuration sampler."),
    out: str = typer.Option(None, "--out", metavar="DIR",
                            help="Folder for the figure and JSON (default: RUN_DIR/stability for a run, "
                                 "<logging.out_dir>/stability/<name> for a spec, i.e. runs/stability/<name>)."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
) -> None:
    """Where does dt cross its damping law's limit (explicit: dt* = 2 / mu_max)? (table and figure)"""
    code = stability_command(source, samples, seed, out, as_json)
    if code:
        raise typer.Exit(code)


def report_command(run_dir: str, out: str | None = None, window: str | None = None, signal: str = "v_breve",
                   embed: bool = True) -> int:
    """``breve report``: write a self-contained HTML (and Markdown) report of a run. A ``window``
    that ``breve diagnose`` would refuse (reversed, outside the run, too short) is refused here
    with the same message (:func:`breve.diagnostics.check_window`), exit 2, nothing written."""
    from breve import diagnostics
    from breve.diagnostics.report import write_report

    from breve.kernels import ensure_warm

    win = diagnostics.parse_window(window)
    if win != (None, None):   # a window given is checked as breve diagnose checks it, before any output
        diagnostics.check_window(run_dir, win)
    ensure_warm()   # the report's diagnosis rebuilds the dynamics with the compiled kernels
    paths = write_report(run_dir, out, win, signal, embed=embed)
    typer.echo(f"report: {paths.html}")
    typer.echo(f"markdown: {paths.markdown}")
    typer.echo(f"figures: {len(paths.figures)} in {paths.html.parent / 'figures'}")
    for note in paths.notes:
        typer.echo(f"note: {note}")
    return EXIT_OK


@app.command("report", cls=_Command)
def report_cmd(
    run_dir: str = typer.Argument(..., help="A run directory written by `breve run`."),
    out: str = typer.Option(None, "--out", metavar="DIR", help="Report folder (default: RUN_DIR/report)."),
    window: str = typer.Option(None, "--window", metavar="T0:T1",
                               help="Diagnosis window in seconds (default: the later half of the scored window)."),
    signal: str = typer.Option("v_breve", "--signal", metavar="NAME", help="Diagnosed signal: v_breve or omega_b."),
    link: bool = typer.Option(False, "--link", help="Link the figures instead of embedding them in the HTML."),
) -> None:
    """Write an HTML and Markdown report of a run: scorecard, ripple evidence, figures."""
    code = report_command(run_dir, out, window, signal, embed=not link)
    if code:
        raise typer.Exit(code)


def _can_open_browser() -> bool:
    """A graphical browser can be opened here: not on a Linux box without a display, where
    :mod:`webbrowser` would fall back to a text browser and take over the terminal."""
    import os

    return not sys.platform.startswith("linux") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def view_command(run_dir: str, port: int = 8080, host: str = "127.0.0.1", open_browser: bool = True,
                 record: bool = False, out: str | None = None, show_progress: bool = True) -> int:
    """``breve view``: serve a run's 3D replay until Ctrl-C (exit 0), or with ``record`` write the
    standalone recording (``out``, default ``RUN_DIR/replay.html``) and exit."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from breve.viewer import load_replay, serve_forever, start_viewer, write_recording

    err = Console(stderr=True)
    if show_progress:
        columns = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
        with Progress(*columns, console=err, transient=True) as bar:
            task = bar.add_task("coverage per face from the logged poses", total=None)
            replay = load_replay(run_dir, progress=lambda _what, done, total: bar.update(task, completed=done,
                                                                                          total=total))
    else:
        replay = load_replay(run_dir)
    typer.echo(f"run: {replay.run_dir} ({replay.status}, {replay.n_steps} steps, {len(replay.frames)} frames)")
    if record:
        path = write_recording(replay, out)
        typer.echo(f"recording: {path} (opens in a browser without a server)")
        return EXIT_OK
    viewer = start_viewer(replay, port=port, host=host)
    typer.echo(f"viewer: {viewer.url}  (Ctrl-C to stop)")
    if open_browser and _can_open_browser():
        import webbrowser

        webbrowser.open(viewer.url)
    try:
        serve_forever(viewer)
    except KeyboardInterrupt:
        typer.echo("viewer stopped", err=True)
    return EXIT_OK


@app.command("view", cls=_Command)
def view_cmd(
    run_dir: str = typer.Argument(..., help="A run directory written by `breve run` (any status)."),
    port: int = typer.Option(8080, "--port", metavar="N", help="HTTP port (the next free one if it is busy)."),
    host: str = typer.Option("127.0.0.1", "--host", metavar="ADDRESS",
                             help="Address to serve on (0.0.0.0 to reach it from other machines)."),
    no_browser: bool = typer.Option(False, "--no-browser", help="Do not open a browser; just print the URL."),
    record: bool = typer.Option(False, "--record",
                                help="Write a standalone HTML recording (opens without a server) and exit."),
    out: str = typer.Option(None, "--out", metavar="FILE",
                            help="Recording file with --record (default: RUN_DIR/replay.html, which "
                                 "`breve report` links)."),
    no_progress: bool = typer.Option(False, "--no-progress", help="No progress bar."),
) -> None:
    """Replay a run in 3D in the web browser: robot, camera frustum, target coloured by coverage, timeline."""
    code = view_command(run_dir, port, host, not no_browser, record, out, not no_progress)
    if code:
        raise typer.Exit(code)


@app.command("campaign", cls=_Command)
def campaign_cmd(
    campaign: str = typer.Argument(..., help="Campaign spec YAML (e.g. specs/campaigns/omega_ripple.yaml)."),
    out: str = typer.Option(None, "--out", metavar="DIR",
                            help="Campaign folder (default: runs/campaigns/<file stem>); reruns resume."),
    workers: int = typer.Option(None, "--workers", metavar="N", min=1,
                                help="Workers of the embedded LocalCluster, at least 1 (default, when the option "
                                     "is left out: one per available core)."),
    scheduler: str = typer.Option(None, "--scheduler", metavar="ADDRESS",
                                  help="Dask scheduler address to join (or set DASK_SCHEDULER_ADDRESS); "
                                       "'synchronous' runs in this process (default: an embedded LocalCluster)."),
    set_: list[str] = typer.Option(None, "--set", metavar="KEY=VALUE",
                                   help="Override applied to every case (repeatable)."),
    as_json: bool = typer.Option(False, "--json", help="Print the results as JSON."),
    no_progress: bool = typer.Option(False, "--no-progress", help="No progress bar."),
) -> None:
    """Run every case of a campaign on Dask; write results.parquet, failures.json and figures."""
    from breve.campaign.commands import campaign_command, default_campaign_dir

    out = out or str(default_campaign_dir(campaign))
    code = campaign_command(campaign, out, workers, scheduler, as_json, set_ or None, not no_progress)
    if code:
        raise typer.Exit(code)


@app.command("replay", cls=_Command)
def replay_cmd(
    campaign_dir: str = typer.Argument(..., help="A campaign folder written by `breve campaign`."),
    case_id: str = typer.Argument(..., help="The case to rerun alone: its id or a unique prefix (c000)."),
    out: str = typer.Option(None, "--out", metavar="DIR",
                            help="Run directory of the replay (default: CAMPAIGN_DIR/replays/CASE_ID)."),
    as_json: bool = typer.Option(False, "--json", help="Print the comparison as JSON."),
) -> None:
    """Rerun one campaign case alone from its archived spec and seed; compare log hashes."""
    from breve.campaign.commands import replay_command

    code = replay_command(campaign_dir, case_id, out, as_json)
    if code:
        raise typer.Exit(code)


baseline_app = typer.Typer(help="Pin and check bit-identical baselines of run logs.", cls=_Group)
app.add_typer(baseline_app, name="baseline")

_STORE_HELP = ("Folder of baseline files (default: runs/baselines, which git ignores; pass your own "
               "to keep baselines in version control).")


@baseline_app.callback(invoke_without_command=True)
def _baseline_root(ctx: typer.Context) -> None:
    """Pin and check bit-identical baselines of run logs."""
    _help_without_command(ctx)


@baseline_app.command("pin", cls=_Command)
def baseline_pin_cmd(
    run_dir: str = typer.Argument(..., help="Run directory to pin."),
    name: str = typer.Argument(..., help="Baseline name."),
    store: str = typer.Option(None, "--store", metavar="DIR", help=_STORE_HELP),
    force: bool = typer.Option(False, "--force", help="Replace an existing baseline of that name."),
) -> None:
    """Record the hashes (and arrays) of every logged signal of a run as a named baseline."""
    from breve.campaign.commands import baseline_pin_command

    code = baseline_pin_command(run_dir, name, store, force)
    if code:
        raise typer.Exit(code)


@baseline_app.command("check", cls=_Command)
def baseline_check_cmd(
    name: str = typer.Argument(..., help="Baseline name."),
    run_dir: str = typer.Option(None, "--run", metavar="RUN_DIR", help="Run to compare (default: rerun the pinned spec)."),
    store: str = typer.Option(None, "--store", metavar="DIR", help=_STORE_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print the diff as JSON."),
) -> None:
    """Compare a run (or a fresh rerun) with a baseline: identical, or which signals changed and by how much."""
    from breve.campaign.commands import baseline_check_command

    code = baseline_check_command(name, run_dir, store, as_json)
    if code:
        raise typer.Exit(code)


def _print_version(value: bool) -> None:
    if value:
        import breve

        typer.echo(f"breve {breve.__version__}")
        raise typer.Exit()


def _help_without_command(ctx: typer.Context) -> None:
    """``breve`` (or ``breve baseline``) alone prints its help and the command list and exits 0,
    as docker, kubectl and cargo do (git exits 1); a missing argument or a bad option is still a
    usage error, exit 2."""
    if ctx.invoked_subcommand is None:
        typer.echo(ctx.get_help())
        raise typer.Exit(0)


@app.callback(invoke_without_command=True)
def _root(
    ctx: typer.Context,
    version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                                 help="Print the version and exit."),
) -> None:
    """Free-flying space manipulator inspection in circumcentroidal (breve) coordinates."""
    _help_without_command(ctx)


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code (0 ok, 2 bad input or usage, 130/143 interrupted by
    SIGINT/SIGTERM)."""
    from breve.console import one_line_warnings
    from breve.errors import RunInterrupted

    # breve's own warnings as one `warning: ...` line on stderr (the message, not where in breve
    # it was raised); others as Python prints them (breve.console).
    with one_line_warnings():
        return _main(argv, RunInterrupted)


def _main(argv: list[str] | None, RunInterrupted) -> int:
    try:
        app(args=argv, prog_name="breve")
    except BreveError as exc:
        typer.echo(f"error: {exc}", err=True)
        return 2
    except SystemExit as exc:  # typer/click end every run with SystemExit(code)
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        if code == 130:   # typer turned a KeyboardInterrupt into Exit(130): find it for the message
            cause, seen = exc.__context__, 0
            while cause is not None and not isinstance(cause, KeyboardInterrupt) and seen < 8:
                cause, seen = cause.__cause__ or cause.__context__, seen + 1
            if isinstance(cause, RunInterrupted):   # a run inside a command (replay, campaign, ...)
                typer.echo(str(cause), err=True)
                return cause.exit_code
            if isinstance(cause, KeyboardInterrupt):
                typer.echo(str(cause) or "interrupted by SIGINT", err=True)  # e.g. during start-up
        return code
    return 0


if __name__ == "__main__":
    sys.exit(main())
