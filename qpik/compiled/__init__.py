"""Compiled kernels of the controllers, each formula written once (numba, or plain Python).

* :mod:`~qpik.compiled.jit` — compiling, and the plain scalar and array runs of one source;
* :mod:`~qpik.compiled.box` — the joint box: braking, jerk stop, precedence;
* :mod:`~qpik.compiled.qp_kernels` — the weighted QP, the progress ratio, the status;
* :mod:`~qpik.compiled.strict_kernels` — the strict cascade's lower stages: keep rule, rows,
  centre check (Lawson–Hanson), lift and snap;
* :mod:`~qpik.compiled.levels_kernels` — the cascade of any number of levels, weighted or
  strict, stage by stage or in one kernel with daqp; :mod:`~qpik.engine.levels` — its driver
  for the tasks form (:class:`~qpik.engine.levels.LevelsStep`);
* :mod:`~qpik.compiled.kinematics` — DH kinematics on packed arrays, ``CompiledKinematics``;
* :mod:`~qpik.compiled.batch_kernels` — the parallel kernels of :mod:`qpik.batch`;
* :mod:`~qpik.compiled.step_kernels` — the hot step's workspace, build and closed form;
* :mod:`~qpik.compiled.daqp_direct` — daqp's C routines called from the kernels;
  :mod:`~qpik.compiled.daqp_binding` — daqp's C structs and library, bound for them;
* :mod:`~qpik.engine.adapters` — daqp.Model, proxqp and osqp on the kernels' buffers;
* :mod:`~qpik.compiled.polish_kernels` — the active-set polish of a solver's point (one source
  for :func:`qpik.solvers.polish` and the osqp/proxqp hot path); its tolerances, working-set
  moves and KKT solve in :mod:`~qpik.compiled.polish_pieces`;
* :mod:`~qpik.engine.hot` — the hot step classes and their result object.

Forward kinematics, the Jacobian and ``∇w`` of DH chains are in :mod:`qpik.compiled.dh_kernels`.
"""
