"""Shared fixtures: the robots under test and seeded random states."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from breve.dynamics import circumcentroidal
from breve.model import load_robot

SPECS = Path(__file__).resolve().parents[1] / "specs"
ROBOT_NAMES = ("ur3_box", "ur5_box", "ur3_7_box", "xarm7_box")
N_STATES = 50


@pytest.fixture(scope="session", params=ROBOT_NAMES)
def robot(request):
    return load_robot(request.param)


@pytest.fixture(scope="session")
def ur3():
    return load_robot("ur3_box")


def random_state(robot, rng: np.random.Generator, s_min_J_floor: float = 0.0, v_scale: float = 1.0):
    """A random (q, v): bus anywhere within 1 m, any attitude, joints within +-pi.

    With ``s_min_J_floor`` > 0, configurations closer to an arm singularity are redrawn.
    """
    model = robot.model
    while True:
        q = np.empty(model.nq)
        q[:3] = rng.uniform(-1.0, 1.0, 3)
        quat = rng.standard_normal(4)
        q[3:7] = quat / np.linalg.norm(quat)
        q[7:] = rng.uniform(-np.pi, np.pi, robot.n_arm)
        v = v_scale * rng.standard_normal(model.nv)
        if s_min_J_floor <= 0.0 or circumcentroidal(robot, q, v).s_min_J >= s_min_J_floor:
            return q, v


def random_states(robot, seed: int, n: int = N_STATES, **kw):
    rng = np.random.default_rng(seed)
    return [random_state(robot, rng, **kw) for _ in range(n)]


def short(seconds: float) -> list[str]:
    """Overrides that cut a mission to ``seconds`` of simulated time."""
    return [f"simulation.duration={seconds}", "simulation.termination=duration"]


#: The diagonal gains of controller.com/base.gains/ee.gains (the seed's law) instead of the
#: reference mission's automatic ones.
DIAGONAL = ["controller.gains=spec"]


#: Overrides under which the reference mission blows up within its first seconds (explicit
#: damping far past its limit, no wheel torque limit to hold it), logged in 50-step segments.
DIVERGING = ["controller.gains=spec", "controller.damping=explicit", "controller.ee.gains.D_rot=5.0",
             "controller.base.torque_limit=null", "logging.segment_steps=50"]


def diverging_run(run_dir: Path):
    """The reference mission under ``DIVERGING`` (20 s at most) written to ``run_dir``; its
    RunResult, status ``diverged`` (the stability warning it raises is expected)."""
    import breve
    from breve.sim.loop import StabilityWarning

    with pytest.warns(StabilityWarning):
        res = breve.run(SPECS / "inspection.yaml", out=run_dir, overrides=short(20) + DIVERGING)
    assert res.status == "diverged"
    return res


@pytest.fixture(scope="session")
def runs(tmp_path_factory):
    """The shipped specs on both plants, shortened, run once per test session (about 40 s).

    Reduced plant (the seed's): ``legacy`` explicit damping at dt 0.03 for 150 s (the ripple is
    fully developed after ~100 s); ``dt010`` explicit at dt 0.01 for 100 s; ``imex_reduced`` the
    reference mission's law for 150 s. Multibody plant: ``imex`` the reference mission for 150 s;
    ``truth`` ``legacy_truth.yaml`` (the legacy law on the true robot) for 150 s; ``dt010_truth``
    the causal test's law on the true robot for 100 s.
    """
    import breve
    from breve.sim.loop import StabilityWarning

    base = tmp_path_factory.mktemp("missions")
    out = {}
    with pytest.warns(StabilityWarning, match=r"dt \* mu_max = 3\.8"):
        out["legacy"] = breve.run(SPECS / "legacy_explicit.yaml", out=base / "legacy", overrides=short(150))
    out["dt010"] = breve.run(SPECS / "omega_ripple_dt010.yaml", out=base / "dt010", overrides=short(100))
    # the seed's diagonal gains under implicit damping (the README's seed table)
    # (on the idealised bus the seed flew: the seed's plant carries no wheel state)
    out["imex"] = breve.run(SPECS / "inspection_ideal.yaml", out=base / "imex", overrides=short(150) + DIAGONAL)
    out["imex_reduced"] = breve.run(SPECS / "inspection_ideal.yaml", out=base / "imex_reduced",
                                    overrides=short(150) + DIAGONAL + ["plant.model=reduced"])
    with pytest.warns(StabilityWarning, match=r"dt \* mu_max = 3\.8"):
        out["truth"] = breve.run(SPECS / "legacy_truth.yaml", out=base / "truth", overrides=short(150))
    out["dt010_truth"] = breve.run(SPECS / "omega_ripple_dt010.yaml", out=base / "dt010_truth",
                                   overrides=short(100) + ["plant.model=multibody"])
    return out


__all__ = ["DIAGONAL", "SPECS", "random_state", "random_states", "pin", "short"]


def pytest_sessionfinish(session, exitstatus):
    """A tolerance switch cannot make a run green: ``RELTOL_SCALE=0`` turns every bound into a
    print and ``RELTOL_SCALE > 1`` loosens them, so either one fails the session after it ran."""
    import tolerance

    if tolerance.SCALE == 0.0 or tolerance.SCALE > 1.0:
        session.exitstatus = 1
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        if reporter is not None:
            reporter.write_line(f"RELTOL_SCALE={tolerance.SCALE:g}: tolerance checks were printed or loosened, "
                                "so this run cannot pass (use it to read residuals, not to test)", red=True)
