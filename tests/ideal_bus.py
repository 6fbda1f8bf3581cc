"""What a mission on the idealised bus (specs/inspection_ideal.yaml) is expected to fail.

Its actuators have no wheel state and no momentum dumping, so over a whole mission its wheels
store several times their capacity (6.53x on the reference mission) and the default
``wheel_momentum_capacity`` gate fails: the tests of the law, the plants and the doctor that fly
it check every other gate.
"""

from __future__ import annotations

WHEEL_GATE = "wheel_momentum_capacity"


def failed_besides_the_wheels(card) -> list[str]:
    """Names of the gated rows of ``card`` (a Scorecard) that failed, the wheel-capacity gate left out."""
    return [r.name for r in card.rows if r.status == "fail" and r.name != WHEEL_GATE]
