"""The decision deadline: each decision's own compute, timed in thread CPU time, in every
mode. A policy over the budget a few frames in a row drops to FBWA (CRITICAL), as a NaN
policy does; time spent waiting (another process holding the CPU, a sleep) is not its
compute and trips nothing."""

from __future__ import annotations

import math
import time

import pytest

from rlpilot.autopilot.controllers import FlightComputer, Measurement
from rlpilot.autopilot.failsafe import Event
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.autopilot.make import make_controller
from rlpilot.autopilot.modes import DEADLINE_MISSED, FALLBACK_ENGAGED, FBWA, GUIDED, MANUAL, ModeManager

TRIM = math.radians(2.238)
ENV = (math.radians(-10), math.radians(10))


class Slow:
    """A controller that spends ``cpu_s`` of CPU (or ``sleep_s`` asleep) on each decision."""

    name = "slow"

    def __init__(self, cpu_s: float = 0.0, sleep_s: float = 0.0, slow_frames: int = 10**9):
        self.cpu_s, self.sleep_s, self.slow_frames = cpu_s, sleep_s, slow_frames
        self.calls = 0
        self.last_raw = 0.0

    def reset(self) -> None:
        pass

    def command(self, m: Measurement, previous: float) -> float:
        self.calls += 1
        if self.calls <= self.slow_frames:
            end = time.thread_time() + self.cpu_s
            while time.thread_time() < end:
                pass
            time.sleep(self.sleep_s)
        return TRIM


def _modes(learned, classical=None, budget_s: float = 0.005, frames: int = 3) -> ModeManager:
    lim = ElevatorLimits()
    fbwa = FlightComputer(classical or make_controller("lqr", lim), lim)
    return ModeManager(fbwa, None if learned is None else FlightComputer(learned, lim), _pwm(), TRIM,
                       lambda: ENV, budget_s=budget_s, budget_frames=frames)


def _pwm():
    from rlpilot.link.pwm import PwmMap

    return PwmMap()


def _fly(m: ModeManager, frames: int) -> list[Event]:
    events = []
    for k in range(frames):
        m.step(Measurement(0.0, 0.0, math.radians(2.0)), 0.02 * k)
        events += m.events
        m.events = []
    return events


def test_a_policy_over_its_budget_three_frames_in_a_row_falls_back_to_fbwa():
    slow = Slow(cpu_s=0.012)
    m = _modes(slow)
    assert m.mode == GUIDED
    events = _fly(m, 2)
    assert m.mode == GUIDED and not events      # two late frames: not yet
    events = _fly(m, 1)
    assert m.mode == FBWA
    [ev] = [e for e in events if e.kind == FALLBACK_ENGAGED]
    assert ev.severity == "critical" and "decision budget" in ev.text and "5.0 ms" in ev.text
    assert m.fault_reason and "3 frames in a row" in m.fault_reason
    calls = slow.calls
    _fly(m, 20)                                 # FBWA flies now: the policy is not asked again
    assert slow.calls == calls and m.mode == FBWA


def test_one_late_frame_between_fast_ones_is_counted_but_flies_on():
    slow = Slow(cpu_s=0.012, slow_frames=2)
    m = _modes(slow)
    _fly(m, 30)
    assert m.mode == GUIDED and m.deadline_misses == 2


def test_waiting_is_not_compute_a_sleeping_policy_is_not_late():
    """Wall time spent off the CPU (what a busy machine costs) does not count."""
    m = _modes(Slow(sleep_s=0.02))
    _fly(m, 6)
    assert m.mode == GUIDED and m.deadline_misses == 0
    assert m.last_cpu_s < 0.005


@pytest.mark.parametrize("mode", [FBWA, MANUAL])
def test_late_in_fbwa_or_manual_is_reported_critical_with_nothing_to_fall_back_to(mode):
    m = _modes(None, classical=Slow(cpu_s=0.012))
    if mode == MANUAL:
        m.set_mode(MANUAL)
        m.protection.limit = lambda p, meas, prev: (Slow(cpu_s=0.012).command(meas, prev) and p, False)
    events = _fly(m, 3)
    assert m.mode == mode
    [ev] = [e for e in events if e.kind == DEADLINE_MISSED]
    assert ev.severity == "critical" and "decision budget" in ev.text


def test_the_budget_is_a_parameter():
    m = _modes(Slow(cpu_s=0.003), budget_s=0.005)
    _fly(m, 5)
    assert m.mode == GUIDED
    m.budget_s = 0.001
    _fly(m, 3)
    assert m.mode == FBWA
