"""The real parts behind the mission ports.

* :mod:`mission.integration.models` — trained :class:`perception.models.ModelSet`
  directories as the mission's identity models and online trainer, the
  ``subjects.json`` that ties each model label to its ANSUR II person, and
  training the pre-trained models on first run.
* :mod:`mission.integration.sim` — ``vehicle.driver: mavlink`` (the MAVLink
  driver; with the simulated clock, against the in-process simulated ArduSub
  in lock-step over loopback) and ``perception.backend: sim`` (the simulated
  divers, camera, pose backend, DRP estimator and pose filter).
* :mod:`mission.integration.world` — the simulated divers of a mission: real
  ANSUR II bodies (the models' people or strangers), placed and turning to
  face the vehicle.

:func:`register` adds them to :mod:`mission.wiring`'s registries; wiring calls
it when it is imported. Heavy libraries are imported only by the builders.
"""

from __future__ import annotations


def register() -> None:
    """Register the ``mavlink`` vehicle driver and the ``sim`` perception backend."""
    from .sim import register as register_sim

    register_sim()
