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

:func:`mission.builtins.register_builtins` names their builders in the
catalog; they are imported only when a mission's parts are built. Heavy
libraries are imported only by the builders.
"""
