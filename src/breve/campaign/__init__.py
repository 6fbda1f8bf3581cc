"""Campaigns: variants and sweeps of a mission on Dask, their results, replay, and baselines.

A campaign spec (:mod:`breve.campaign.spec`) names a base mission and its axes; every case is
run by :func:`breve.run` on a Dask cluster (:mod:`breve.campaign.execute`), published into
``<out_dir>/cases/<case_id>`` by rename once finished, and tabulated
(:mod:`breve.campaign.results`)::

    from breve.campaign import run_campaign, replay_case, campaign_report
    result = run_campaign("specs/campaigns/omega_ripple.yaml", "runs/omega_ripple", workers=4)
    print(result.render())
    campaign_report(result.out_dir)
    replay_case(result.out_dir, result.records[0]["case_id"])

Layout of a campaign folder::

    <out_dir>/
      campaign.json        spec, entropy, cases (values, seed, spawn key, spec hash), provenance,
                           sessions (one per invocation: time, run/resumed counts, scheduler)
      specs/<case_id>.json resolved spec of every case (or its error), for replay
      cases/<case_id>/     the published run directory (breve.runlog layout) + case.json
      cases/.<case_id>.attempt-*   an attempt in progress (hidden; never a partial case)
      results.parquet      one row per case (columns: breve.campaign.results)
      results.csv          the same table
      failures.json        cases that failed, diverged or were lost: attempts, error
      figures/*.png        comparison figures (campaign_report)
      report.md            the table, failures and figures
      replays/<case_id>/   runs made by replay_case
      .campaign.lock       held by the running driver (removed when it ends)

Baselines (:mod:`breve.campaign.baseline`): :func:`pin_baseline` keeps a run's array hashes (and
arrays) as ``<store>/<name>.json`` + ``.npz`` (default store ``runs/baselines``);
:func:`check_baseline` compares a run, or a re-run of the pinned spec, signal by signal.
"""

from breve.campaign._files import CampaignError
from breve.campaign.baseline import BaselineDiff, BaselineError, SignalDiff, check_baseline, pin_baseline
from breve.campaign.execute import MAX_ATTEMPTS, CampaignResult, jobqueue_cluster, local_cluster, run_campaign
from breve.campaign.replay import archived_spec, replay_case, resolve_case_id
from breve.campaign.report import campaign_report
from breve.campaign.results import read_results, ripple_verdict
from breve.campaign.spec import Case, CampaignSpec, SeedCount, load_campaign, plan_cases

__all__ = [
    "MAX_ATTEMPTS",
    "BaselineDiff",
    "BaselineError",
    "CampaignError",
    "CampaignResult",
    "CampaignSpec",
    "Case",
    "SeedCount",
    "SignalDiff",
    "archived_spec",
    "campaign_report",
    "check_baseline",
    "jobqueue_cluster",
    "load_campaign",
    "local_cluster",
    "pin_baseline",
    "plan_cases",
    "read_results",
    "replay_case",
    "resolve_case_id",
    "ripple_verdict",
    "run_campaign",
]
