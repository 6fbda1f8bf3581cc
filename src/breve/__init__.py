"""breve: free-flying space manipulator inspection in circumcentroidal coordinates."""

__version__ = "0.1.0.dev0"

from breve.errors import RunInterrupted  # noqa: E402  (light: no dependency of breve's own)


def run(spec, out=None, overrides=None, progress=None, planning=None):
    """Run one mission; see :func:`breve.api.run`."""
    from breve.sim.interrupt import StartupSigint

    with StartupSigint():  # Ctrl-C during the imports and set-up is honoured (see there)
        from breve.api import run as _run

        return _run(spec, out=out, overrides=overrides, progress=progress, planning=planning)


def resume(run_dir, force=False, progress=None):
    """Continue a killed, interrupted or disk-full run from its last checkpoint; see
    :func:`breve.api.resume`."""
    from breve.sim.interrupt import StartupSigint

    with StartupSigint():
        from breve.api import resume as _resume

        return _resume(run_dir, force=force, progress=progress)
