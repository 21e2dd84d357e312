"""Adapters from simulators and recorded data to the pure core (the only modules importing them).

* :mod:`.highway`: highway-env and gymnasium: lanes, observation, the planner environment and
  its gymnasium ids;
* :mod:`.sumo`: SUMO through libsumo: networks, traffic and lane-change intent;
* :mod:`.recordings`: readers of recorded trajectories (CommonRoad, NGSIM, highD, CSV).
"""
