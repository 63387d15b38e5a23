"""The simulator: what runs around the controller, never imported by it.

* :mod:`qpik.sim.plant`, :mod:`qpik.sim.plants` — what the commands drive (kinematic lag,
  MuJoCo);
* :mod:`qpik.sim.estimator` — the end-effector estimate from noisy measurements;
* :mod:`qpik.sim.loop` — the closed loop (plant, estimator, log at one state);
* :mod:`qpik.sim.simulate` — the methods that run in it and :func:`~qpik.sim.simulate.simulate`;
* :mod:`qpik.sim.log` — one log format for every method;
* :mod:`qpik.sim.scenario` — the scenario TOML, validated into typed tables;
* :mod:`qpik.sim.metrics` — the metrics of a log and the limit checker;
* :mod:`qpik.sim.report`, :mod:`qpik.sim.results_json` — the outputs of ``qpik reproduce``.

Data flows one way: the simulator imports the controller library, not the reverse.
"""
