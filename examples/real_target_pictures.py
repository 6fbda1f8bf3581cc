"""Pictures of each target's coverage in a finished ``real_targets`` campaign (the README's).

    breve campaign specs/campaigns/real_targets.yaml --out runs/real_targets
    python examples/real_target_pictures.py runs/real_targets [--out docs/images/real_targets]

One PNG per case, named after its target and aim, coloured as ``breve view`` colours the target
at the run's last step (breve.viewer.still).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from breve.campaign.results import read_results
from breve.viewer.replay import load_replay
from breve.viewer.still import coverage_still


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("campaign", type=Path, help="a finished real_targets campaign folder")
    parser.add_argument("--out", type=Path, default=Path("docs/images/real_targets"), help="folder for the PNGs")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for row in read_results(args.campaign):
        name = f"{Path(row['target.mesh']).stem}_{row['guidance.camera.aim']}.png"
        path = coverage_still(load_replay(args.campaign / "cases" / row["case_id"]), args.out / name)
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
