"""Entry points that run a plant: one closed loop, a batch, an open loop, the rig.

- :mod:`pamsim.run.simulation`: :func:`~pamsim.run.simulation.simulate`, one closed loop
  (compiled kernel or the ``solve_ivp`` oracle);
- :mod:`pamsim.run.batch`: :func:`~pamsim.run.batch.simulate_batch`, many runs on a pool
  of threads, metrics per run;
- :mod:`pamsim.run.open_loop`: the knee under a recorded valve command;
- :mod:`pamsim.run.rig`: the single-muscle rig of the paper's Section III;
- :mod:`pamsim.run.policy`: a Python policy's loop; :mod:`pamsim.run.trace`: a
  controller's inner state along a run;
- :mod:`pamsim.run.result`: :class:`~pamsim.run.result.SimulationResult`, named signals with
  units, metrics and files.
"""
