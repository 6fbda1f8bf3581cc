"""Command functions of ``breve campaign``, ``breve replay`` and ``breve baseline``.

Each returns the exit code and prints like ``breve run``: human text on stdout (or JSON with
``as_json``), progress on stderr. Bad input raises :class:`~breve.errors.BreveError`, which the
CLI's ``main`` turns into exit code 2 with the message. Exit codes:

* ``campaign_command``: 0 every case complete, 1 some case failed, diverged or was lost (see
  ``failures.json``).
* ``replay_command``: 0 the replay's arrays equal the original's (or there is no original to
  compare), 1 they differ, 3 the replay diverged.
* ``baseline_pin_command``: 0.
* ``baseline_check_command``: 0 identical, 1 differs.
* ``report_command``: 0.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from rich.console import Console

EXIT_OK, EXIT_DIFFERS, EXIT_DIVERGED = 0, 1, 3


def campaign_progress(console: Console):
    """A compact progress bar for ``run_campaign`` (fits 80 columns up to 9999 cases) and its
    ``progress(done, total, record)`` callback: ``cases ━━━ 3/8 0:00:12 eta 00:20 c002 complete``,
    then ``, N not ok`` once a case has failed, diverged or been lost."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, \
        TimeRemainingColumn

    columns = (TextColumn("cases"), BarColumn(bar_width=16), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("eta"), TimeRemainingColumn(compact=True), TextColumn("{task.fields[last]}"))
    bar = Progress(*columns, console=console)
    task = bar.add_task("cases", total=None, last="")
    bad = 0

    def progress(done, total, rec):
        nonlocal bad
        last = ""
        if rec is not None:
            bad += rec["status"] != "complete"
            # The index part of the id: the axis values are in the results table.
            last = f"{rec['case_id'].split('-', 1)[0]} {rec['status']}" + (f", {bad} not ok" if bad else "")
        bar.update(task, completed=done, total=total, last=last)

    return bar, progress


def default_campaign_dir(path: str) -> Path:
    """Where ``breve campaign SPEC`` writes without ``--out``: ``runs/campaigns/<file stem>``,
    beside the runs (git-ignored) rather than in the current folder."""
    from breve.spec.schema import RUNS_DIR

    return Path(RUNS_DIR) / "campaigns" / Path(path).stem


def campaign_command(path: str, out: str, workers: int | None = None, scheduler: str | None = None,
                     as_json: bool = False, overrides: list[str] | None = None,
                     show_progress: bool = True, report: bool = True) -> int:
    """``breve campaign SPEC --out DIR [--workers N] [--scheduler ADDR] [--set k=v] [--json]``."""
    from breve.campaign.execute import run_campaign
    from breve.campaign.report import campaign_report
    from breve.campaign.results import summary_table
    from breve.campaign.spec import load_campaign

    spec = load_campaign(path)   # a bad spec is reported before any progress bar is drawn
    if show_progress and not as_json:
        bar, progress = campaign_progress(Console(stderr=True))
        with bar:
            result = run_campaign(spec, out, workers=workers, scheduler=scheduler, progress=progress,
                                  extra_overrides=overrides)
    else:
        result = run_campaign(spec, out, workers=workers, scheduler=scheduler, extra_overrides=overrides)
    figures = campaign_report(result.out_dir) if report else []
    if as_json:
        print(json.dumps({"out_dir": str(result.out_dir), "n_cases": len(result.records), "n_run": result.n_run,
                          "n_resumed": result.n_resumed, "reruns": result.reruns, "wall_time_s": result.wall_time,
                          "entropy": result.entropy, "results": str(result.paths["results"]),
                          "failures": [r["case_id"] for r in result.failures],
                          "figures": [str(p) for p in figures], "rows": result.rows()}, indent=2, default=str))
    else:
        # Sized to the terminal (120 columns when piped); every column is in results.csv.
        console = Console() if sys.stdout.isatty() else Console(width=120)
        console.print(summary_table(result.rows(), result.spec.axis_keys, result.title, width=console.width))
        console.print(f"full table: {result.paths['csv']} (and .parquet); manifest: {result.paths['manifest']}")
        for line in result.reruns:   # plain echo: rich would wrap the path
            print(f"note: {line}")
        if figures:
            console.print(f"report: {figures[-1]}")
        if result.failures:
            console.print(f"[red]{len(result.failures)} case(s) did not complete[/red]: see {result.paths['failures']}")
    return EXIT_OK if result.ok else EXIT_DIFFERS


def replay_command(campaign_dir: str, case_id: str, out: str | None = None, as_json: bool = False) -> int:
    """``breve replay CAMPAIGN_DIR CASE_ID [--out DIR]``: rerun one case alone, compare its hashes.

    ``CASE_ID`` may be a unique prefix of the id (``c000``); an ambiguous one is an error listing
    the ids it begins.
    """
    from breve.campaign.execute import CASES_DIR
    from breve.campaign.replay import replay_case, resolve_case_id
    from breve.runlog import open_run

    case_id = resolve_case_id(campaign_dir, case_id)
    run_dir = replay_case(campaign_dir, case_id, out)
    replay = open_run(run_dir)
    original_dir = Path(campaign_dir) / CASES_DIR / case_id
    same = None
    if original_dir.is_dir():
        same = open_run(original_dir).array_hashes() == replay.array_hashes()
    if as_json:
        print(json.dumps({"run_dir": str(run_dir), "status": replay.status, "identical_to_original": same}, indent=2))
    else:
        verdict = {None: "no published original to compare", True: "arrays identical to the original",
                   False: "arrays DIFFER from the original"}[same]
        print(f"replayed {case_id} into {run_dir}: {replay.status}, {replay.n_steps} steps; {verdict}")
    if replay.status == "diverged":
        return EXIT_DIVERGED
    return EXIT_DIFFERS if same is False else EXIT_OK


def baseline_pin_command(run_dir: str, name: str, store: str | None = None, force: bool = False) -> int:
    """``breve baseline pin RUN_DIR NAME [--store DIR] [--force]`` (default store ``runs/baselines``)."""
    from breve.campaign.baseline import DEFAULT_STORE, pin_baseline

    path = pin_baseline(run_dir, name, Path(store) if store else DEFAULT_STORE, force=force)
    print(f"pinned baseline '{name}': {path} (arrays in {path.with_suffix('.npz').name})")
    return EXIT_OK


def baseline_check_command(name: str, run_dir: str | None = None, store: str | None = None,
                           as_json: bool = False) -> int:
    """``breve baseline check NAME [--run RUN_DIR] [--store DIR]``: without RUN_DIR the pinned spec is
    re-run (default store ``runs/baselines``)."""
    from breve.campaign.baseline import DEFAULT_STORE, check_baseline

    diff = check_baseline(name, run_dir, Path(store) if store else DEFAULT_STORE)
    print(json.dumps(diff.to_json(), indent=2) if as_json else diff.render())
    return EXIT_OK if diff.identical else EXIT_DIFFERS


def report_command(campaign_dir: str) -> int:
    """``breve campaign-report CAMPAIGN_DIR``: (re)write figures/ and report.md."""
    from breve.campaign.report import campaign_report

    for path in campaign_report(campaign_dir):
        print(path)
    return EXIT_OK
