"""``stairs up``: the daemons started from their systemd unit files, supervised as systemd would.

On a robot or PC with systemd the units in ``config/systemd/`` install as they
are (README, "As systemd services"). Everywhere else ``stairs up`` reads the
very same files and plays systemd's part: :mod:`~runtime.supervisor.units`
reads them (their lines and values: :mod:`~runtime.supervisor.unit_syntax`),
:mod:`~runtime.supervisor.supervisor` runs and watches the services (READY,
watchdog, restart; each as a :mod:`~runtime.supervisor.unit_run`),
:mod:`~runtime.supervisor.commands` is
``stairs up``, ``ps``, ``down`` and ``logs``.
"""
