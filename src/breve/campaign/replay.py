"""Replaying one case of a campaign alone, from its archived resolved spec (R11 c and R12 of
docs/reliability.md)."""

from __future__ import annotations

from pathlib import Path

from breve.campaign._files import CampaignError, read_json
from breve.campaign.execute import CASES_DIR, SPECS_DIR

__all__ = ["replay_case", "archived_spec", "resolve_case_id"]


def _case_ids(campaign_dir: Path) -> list[str]:
    """Ids of the campaign's cases: every case has ``specs/<id>.json``; published ones ``cases/<id>``."""
    ids = set()
    specs_dir, cases_dir = campaign_dir / SPECS_DIR, campaign_dir / CASES_DIR
    if specs_dir.is_dir():
        ids.update(p.stem for p in specs_dir.glob("*.json") if not p.name.startswith("."))
    if cases_dir.is_dir():
        ids.update(p.name for p in cases_dir.iterdir() if p.is_dir() and not p.name.startswith("."))
    return sorted(ids)


def resolve_case_id(campaign_dir: Path | str, case_id: str) -> str:
    """The full id of a case given by its id or by a unique prefix of it (``c000`` for
    ``c000-dt=0.03-damping=explicit``).

    Raises:
        CampaignError: no case id begins with ``case_id``, or several do (the message lists them).
    """
    campaign_dir = Path(campaign_dir)
    known = _case_ids(campaign_dir)
    if case_id in known:
        return case_id
    matches = [k for k in known if k.startswith(case_id)]
    if len(matches) == 1:
        return matches[0]
    if not matches:
        hint = f"; cases: {', '.join(known[:8])}{' ...' if len(known) > 8 else ''}" if known else ""
        raise CampaignError(f"{campaign_dir}: no case '{case_id}' in this campaign folder{hint}")
    shown = "\n".join(f"  {m}" for m in matches[:20])
    more = f"\n  ... and {len(matches) - 20} more" if len(matches) > 20 else ""
    raise CampaignError(f"{campaign_dir}: case '{case_id}' is ambiguous, {len(matches)} case ids begin with it "
                        f"(give more of the id):\n{shown}{more}")


def archived_spec(campaign_dir: Path | str, case_id: str) -> dict:
    """The resolved spec (JSON form) case ``case_id`` ran with.

    From ``cases/<id>/spec.json`` (what the published run logged), else ``specs/<id>.json``
    (written for every case when the campaign starts, so failed and lost cases replay too).

    ``case_id`` may be a unique prefix of the id (see :func:`resolve_case_id`).

    Raises:
        CampaignError: no such case, or an ambiguous prefix; SpecError: the case's spec was
            invalid (its error is re-raised).
    """
    from breve.errors import SpecError

    campaign_dir = Path(campaign_dir)
    case_id = resolve_case_id(campaign_dir, case_id)
    run_spec = campaign_dir / CASES_DIR / case_id / "spec.json"
    if run_spec.is_file():
        return read_json(run_spec)
    entry_path = campaign_dir / SPECS_DIR / f"{case_id}.json"
    if not entry_path.is_file():   # a published case without its specs/ entry (a folder copied by hand)
        raise CampaignError(f"{campaign_dir}: case '{case_id}' has no archived spec ({entry_path} is missing)")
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
        case_id: the case's id (``cases/<case_id>``), or a unique prefix of it (``c000``).
        out: run directory to create; default ``<campaign_dir>/replays/<full case id>`` (``-2``,
            ``-3`` ... if taken).

    Returns:
        The new run directory. Same spec (seed included) and same platform and versions give
        bit-identical arrays (compare ``open_run(...).array_hashes()``).
    """
    import breve

    case_id = resolve_case_id(campaign_dir, case_id)
    spec = archived_spec(campaign_dir, case_id)
    run_dir = Path(out) if out is not None else _fresh(Path(campaign_dir) / "replays" / case_id)
    result = breve.run(spec, out=run_dir)
    result.raise_if_interrupted()   # SIGTERM: a partial replay must not be compared as if it were one
    return result.run_dir
