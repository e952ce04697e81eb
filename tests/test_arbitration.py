"""Constraint arbitration: hysteresis against chattering, beta^2 switches (§IV.C)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wbc.exceptions import MissionDefinitionError
from wbc.mission import ArbitratedPotential, Arbitrator

DT = 0.01


class FakePotential:
    """A potential with a constant value and gradient."""

    def __init__(self, name: str, value: float) -> None:
        self.name = name
        self.value = value

    def compute_gradient(self, state: object) -> np.ndarray:
        return np.array([self.value, -self.value])


def by_time(table: dict[str, np.ndarray]):
    """Criticality functions reading a scripted signal at the tick index (the state)."""
    return {name: (lambda k, s=signal: float(s[k])) for name, signal in table.items()}


def count_changes(arbitrator: Arbitrator, ticks: int) -> int:
    for k in range(ticks):
        arbitrator.update(k, k * DT)
    return len(arbitrator.switches)


def single_boundary_signal() -> np.ndarray:
    """Rise past 0.7, then oscillate around 0.5 (+-0.08, noise +-0.015), then fall."""
    rng = np.random.default_rng(42)
    t = np.arange(0.0, 10.0, DT)
    hover = (
        0.5 + 0.08 * np.sin(2 * math.pi * 3.0 * t) + rng.uniform(-0.015, 0.015, t.size)
    )
    rise = np.clip(t / 1.0, 0.0, 1.0) * 0.7
    fall = np.clip((10.0 - t) / 2.0, 0.0, 1.0) * 0.5
    return np.where(t < 1.0, rise, np.where(t < 8.0, hover, fall))


def test_hysteresis_stops_chattering_around_one_threshold():
    signal = single_boundary_signal()
    criticality = by_time({"obstacle": signal})["obstacle"]
    potential = FakePotential("obstacle", 1.0)
    with_hysteresis = Arbitrator(
        [ArbitratedPotential(potential, criticality, activate_at=0.6, release_at=0.4)]
    )
    changes = count_changes(with_hysteresis, signal.size)
    assert changes <= 2
    assert [s.target for s in with_hysteresis.switches] == ["obstacle", None]
    equal = Arbitrator(
        [ArbitratedPotential(potential, criticality, activate_at=0.5, release_at=0.5)]
    )
    assert count_changes(equal, signal.size) > 10


def test_hysteresis_stops_chattering_between_two_antagonist_potentials():
    """Held between two obstacles: c_A and c_B cross each other around 0.7."""
    rng = np.random.default_rng(42)
    t = np.arange(0.0, 6.0, DT)
    sway = 0.03 * np.sin(2 * math.pi * 2.0 * t) + rng.uniform(-0.01, 0.01, t.size)
    ramp = np.clip(t / 0.5, 0.0, 1.0)
    table = {"left": ramp * (0.7 + sway), "right": ramp * (0.7 - sway)}
    functions = by_time(table)

    def arbitrator(activate_at: float, release_at: float) -> Arbitrator:
        return Arbitrator(
            [
                ArbitratedPotential(
                    FakePotential(name, 1.0), functions[name], activate_at, release_at
                )
                for name in ("left", "right")
            ]
        )

    assert count_changes(arbitrator(0.6, 0.45), t.size) <= 2
    assert count_changes(arbitrator(0.6, 0.6), t.size) > 10


def test_most_critical_active_potential_is_selected_and_takes_over_by_margin():
    signals = {
        "joint_limit": np.array([0.0, 0.7, 0.7, 0.7, 0.7, 0.2]),
        "obstacle": np.array([0.0, 0.0, 0.8, 0.95, 0.95, 0.95]),
    }
    functions = by_time(signals)
    arbitrator = Arbitrator(
        [
            ArbitratedPotential(FakePotential(n, 1.0), functions[n], 0.6, 0.4)
            for n in signals
        ],
        blend_time=0.0,
    )
    selected = [arbitrator.update(k, k * DT).selected for k in range(6)]
    # 0.8 - 0.7 < 0.2 margin: no take-over at k = 2; 0.95 - 0.7 >= 0.2 at k = 3
    assert selected == [
        None,
        "joint_limit",
        "joint_limit",
        "obstacle",
        "obstacle",
        "obstacle",
    ]
    switch = arbitrator.switches[1]
    assert switch.source == "joint_limit" and switch.target == "obstacle"
    assert "exceeds joint_limit 0.7" in switch.reason


def test_release_hands_over_to_the_next_active_potential_with_a_reason():
    signals = {"a": np.array([0.9, 0.9, 0.1]), "b": np.array([0.7, 0.7, 0.7])}
    functions = by_time(signals)
    arbitrator = Arbitrator(
        [
            ArbitratedPotential(FakePotential(n, 1.0), functions[n], 0.6, 0.4)
            for n in "ab"
        ]
    )
    outputs = [arbitrator.update(k, k * DT) for k in range(3)]
    assert [o.selected for o in outputs] == ["a", "a", "b"]
    assert outputs[0].active == ("a", "b")
    reason = arbitrator.switches[-1].reason
    assert "a released: 0.1 < 0.4" in reason and "b most critical active" in reason


def test_switch_blends_potentials_with_beta_squared():
    signals = {"a": np.r_[np.full(100, 0.9), np.full(200, 0.0)], "b": np.full(300, 0.7)}
    functions = by_time(signals)
    pa, pb = FakePotential("a", 1.0), FakePotential("b", 10.0)
    blend_time = 0.5
    arbitrator = Arbitrator(
        [
            ArbitratedPotential(pa, functions["a"], 0.6, 0.4),
            ArbitratedPotential(pb, functions["b"], 0.6, 0.4),
        ],
        blend_time=blend_time,
    )
    values = []
    for k in range(300):
        out = arbitrator.update(k, k * DT)
        value = float(out.combine(lambda p: p.value))
        values.append(value)
        if k >= 100:  # a released at k = 100, b takes over
            beta = min((k - 100) * DT / blend_time, 1.0)
            expected = 10.0 * beta**2 + 1.0 * (1.0 - beta**2)
            assert value == pytest.approx(expected)
            assert out.weight_new == pytest.approx(beta**2)
            assert out.weight_old == pytest.approx(1.0 - beta**2)
            assert out.previous == "a"
        gradient = out.combine(lambda p: p.compute_gradient(None), default=np.zeros(2))
        np.testing.assert_allclose(gradient, [value, -value])
    jumps = np.abs(np.diff(values))
    ordinary_beta_step = DT / blend_time
    assert jumps.max() <= 2 * ordinary_beta_step * (10.0 - 1.0) + 1e-9


def test_activation_from_nothing_fades_in_and_nothing_is_weighted_at_first():
    signal = {"a": np.r_[np.zeros(10), np.full(90, 0.9)]}
    arbitrator = Arbitrator(
        [ArbitratedPotential(FakePotential("a", 2.0), by_time(signal)["a"], 0.6, 0.4)],
        blend_time=0.2,
    )
    out = arbitrator.update(0, 0.0)
    assert out.selected is None and out.weights == {}
    assert out.combine(lambda p: p.value, default=0.0) == 0.0
    for k in range(1, 100):
        out = arbitrator.update(k, k * DT)
        if k == 15:  # 0.05 s after the switch at k = 10: beta = 0.25
            assert out.weights["a"] == pytest.approx(0.0625)
    assert out.weights == {"a": 1.0}


def test_nan_criticality_keeps_the_previous_state():
    values = iter([0.9, math.nan, math.nan, 0.1])
    potential = ArbitratedPotential(
        FakePotential("a", 1.0), lambda _: next(values), 0.6, 0.4
    )
    arbitrator = Arbitrator([potential])
    selected = [arbitrator.update(None, k * DT).selected for k in range(4)]
    assert selected == ["a", "a", "a", None]


def test_equal_thresholds_are_allowed_but_inverted_ones_are_not():
    potential = FakePotential("a", 1.0)
    ArbitratedPotential(potential, lambda s: 0.0, activate_at=0.5, release_at=0.5)
    with pytest.raises(MissionDefinitionError, match="must be <= activate_at"):
        ArbitratedPotential(potential, lambda s: 0.0, activate_at=0.4, release_at=0.6)
    with pytest.raises(MissionDefinitionError, match="finite"):
        ArbitratedPotential(
            potential, lambda s: 0.0, activate_at=math.inf, release_at=0.1
        )
    with pytest.raises(MissionDefinitionError, match="give a name"):
        ArbitratedPotential(object(), lambda s: 0.0, 0.6, 0.4)
    with pytest.raises(MissionDefinitionError, match="callable"):
        ArbitratedPotential(potential, 0.5, 0.6, 0.4)  # type: ignore[arg-type]
    p = ArbitratedPotential(potential, lambda s: 0.0, 0.6, 0.4)
    with pytest.raises(MissionDefinitionError, match="duplicate potential names"):
        Arbitrator([p, ArbitratedPotential(potential, lambda s: 0.0, 0.6, 0.4)])
    with pytest.raises(MissionDefinitionError, match="blend_time"):
        Arbitrator([p], blend_time=-1.0)
