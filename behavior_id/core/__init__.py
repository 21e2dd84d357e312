"""Pure math of the testbed, one subpackage per role.

* :mod:`.models`: motion models (constant velocity, sinusoidal lane change, lane target,
  single track);
* :mod:`.filters`: Kalman steps, the Gaussian mixture, the batched MMAE and IMM banks and
  their predictions;
* :mod:`.roads`: reference paths and lane maps, and lane maps estimated from positions;
* :mod:`.tracking`: banks over traffic: tracks keyed by vehicle id, the bank settings and
  variants, their lane rules, measurement noise and recordings;
* :mod:`.truth`: the ground truth runs are scored on (synthetic, from positions, from a
  simulator's lane truth);
* :mod:`.scoring`: detection times and the traffic metrics;
* :mod:`.calibration`: the lateral models fitted to trajectories;
* :mod:`.risk`: pair risk, risk maps and the risk-aware planner.

:mod:`.argument_checks` is shared by them all. Arrays in, arrays out: nothing here imports a
simulator (gymnasium, highway_env, SUMO, CommonRoad) or matplotlib, nor the layers above.
"""
