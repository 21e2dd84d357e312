"""Long runs keep flat state: weak vehicle ids and forgotten noise walks."""

from __future__ import annotations

import gc

import numpy as np

from behavior_id.adapters.highway.traffic_recording import VehicleIds
from behavior_id.benchmarks.soak import run_soak
from behavior_id.core.tracking.measurement_noise import MeasurementNoise, NoiseModel


class Car:
    """A stand-in for a highway-env vehicle (any object that can be weakly referenced)."""


def test_vehicle_ids_are_stable_never_reused_and_forget_vehicles_that_are_gone():
    ids = VehicleIds()
    cars = [Car() for _ in range(5)]
    assert [ids.of(c) for c in cars] == [0, 1, 2, 3, 4]
    assert ids.of(cars[2]) == 2
    del cars[1:3]
    gc.collect()
    np.testing.assert_array_equal(ids.alive(), [0, 3, 4])
    assert len(ids) == 3
    assert ids.of(Car()) == 5  # a new vehicle never takes a freed id
    assert ids.issued == 6


def test_forgetting_drops_exactly_the_vehicles_not_kept():
    noise = MeasurementNoise(NoiseModel(0.0, brownian_std=1.0), np.random.default_rng(0))
    ids = np.array([3, 5, 8])
    first = noise.measure(ids, np.zeros((3, 2)), 1.0)
    noise.forget(np.array([5, 8]))
    assert len(noise) == 2
    again = noise.measure(ids, np.zeros((3, 2)), 1.0)
    replay = np.random.default_rng(0)  # measure draws white, walk steps, dropouts
    _, steps1, _ = replay.standard_normal((3, 2)), replay.standard_normal((3, 2)), replay.random(3)
    _, steps2, _ = replay.standard_normal((3, 2)), replay.standard_normal((3, 2)), replay.random(3)
    np.testing.assert_allclose(first, steps1, atol=1e-15)
    # vehicle 3 starts a new walk at 0; vehicles 5 and 8 continue theirs
    np.testing.assert_allclose(again[0], steps2[0], atol=1e-15)
    np.testing.assert_allclose(again[1:], steps1[1:] + steps2[1:], atol=1e-15)


def test_a_soak_run_with_traffic_coming_and_going_keeps_bounded_state():
    """Half a simulated minute, 60 m sensor: many vehicles pass, the observer's state stays
    within the vehicles on the road."""
    vehicles = 12
    table = run_soak(0.5, vehicles, 60.0, None, sample_s=10.0, progress=False)
    assert len(table) == 3
    last = table.iloc[-1]
    assert last["removed"] > 0 and last["spawned"] > 0
    assert last["vehicles_seen"] > vehicles + 1  # new vehicles came: the traffic was renewed
    assert (table["vehicles_known"] <= vehicles + 1 + 10).all()  # live ones only
    for column in ("noise_walks", "tracks"):
        assert (table[column] <= table["vehicles_known"]).all(), column
    assert table["rss_mib"].gt(0).all()
