"""The compiled steps' drivers: the Python side around the kernels of :mod:`qpik.compiled`.

* :mod:`~qpik.engine.hot` — the hot step classes (:class:`~qpik.engine.hot.QPHotPath`,
  :class:`~qpik.engine.hot.DLSHotPath`) on one preallocated workspace;
* :mod:`~qpik.engine.general` — the general QP forms of the hot step (a pose twist, rows, a
  task weight, task scaling, the strict priority);
* :mod:`~qpik.engine.tasks` — the tasks form of built-in tasks in one kernel call per step
  (:class:`~qpik.engine.tasks.TaskProgram`, kept per list by
  :class:`~qpik.engine.tasks.Programs`);
* :mod:`~qpik.engine.levels` — the compiled cascade of the tasks form for the other lists
  (:class:`~qpik.engine.levels.LevelsStep`);
* :mod:`~qpik.engine.adapters` — daqp.Model, proxqp and osqp on the kernels' buffers;
* :mod:`~qpik.engine.results` — the lazily filled step result of the hot path.

Which controller gets which step is decided in :mod:`qpik.hotpath`. The kernels themselves
(:mod:`qpik.compiled`) import nothing from here or above.
"""
