"""Replaying one case of a campaign alone, from its archived resolved spec (R11 c, R12)."""

from __future__ import annotations

from pathlib import Path

from breve.campaign._files import CampaignError, read_json
from breve.campaign.execute import CASES_DIR, SPECS_DIR

__all__ = ["replay_case", "archived_spec"]


def archived_spec(campaign_dir: Path | str, case_id: str) -> dict:
    """The resolved spec (JSON form) case ``case_id`` ran with.

    From ``cases/<id>/spec.json`` (what the published run logged), else ``specs/<id>.json``
    (written for every case when the campaign starts, so failed and lost cases replay too).

    Raises:
        CampaignError: no such case; SpecError: the case's spec was invalid (its error is re-raised).
    """
    from breve.errors import SpecError

    campaign_dir = Path(campaign_dir)
    run_spec = campaign_dir / CASES_DIR / case_id / "spec.json"
    if run_spec.is_file():
        return read_json(run_spec)
    entry_path = campaign_dir / SPECS_DIR / f"{case_id}.json"
    if not entry_path.is_file():
        specs_dir = campaign_dir / SPECS_DIR
        known = sorted(p.stem for p in specs_dir.glob("*.json")) if specs_dir.is_dir() else []
        hint = f"; cases: {', '.join(known[:8])}{' ...' if len(known) > 8 else ''}" if known else ""
        raise CampaignError(f"{campaign_dir}: no case '{case_id}' in this campaign folder{hint}")
    entry = read_json(entry_path)
    if entry.get("spec") is None:
        raise SpecError(f"case {case_id} has no valid spec: {entry.get('error')}", location=str(entry_path))
    return entry["spec"]


def _fresh(path: Path) -> Path:
    candidate, i = path, 1
    while candidate.exists():
        i += 1
        candidate = path.with_name(f"{path.name}-{i}")
    return candidate


def replay_case(campaign_dir: Path | str, case_id: str, out: Path | str | None = None) -> Path:
    """Run case ``case_id`` of a campaign again, alone, into a new run directory.

    Args:
        campaign_dir: the campaign folder.
        case_id: the case's id (``cases/<case_id>``).
        out: run directory to create; default ``<campaign_dir>/replays/<case_id>`` (``-2``, ``-3``
            ... if taken).

    Returns:
        The new run directory. Same spec (seed included) and same platform and versions give
        bit-identical arrays (compare ``open_run(...).array_hashes()``).
    """
    import breve

    spec = archived_spec(campaign_dir, case_id)
    run_dir = Path(out) if out is not None else _fresh(Path(campaign_dir) / "replays" / case_id)
    return breve.run(spec, out=run_dir).run_dir
