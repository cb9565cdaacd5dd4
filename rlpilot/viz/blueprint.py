"""The Rerun layout as code: the series' names, colours and widths (logged once, static),
and the blueprints sent with the recordings (imports rerun).

No empty panels: :func:`default_blueprint` has the gust panel only with gusts, the policy's
panels (inputs, raw output) only with a policy, the step-response table only where one is
logged (demo, eval); MANUAL/arming and the pilot's panels always.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

from rlpilot import viz as _v

Color = tuple[int, int, int]

# name, colour (RGB) and width of each scalar series; logged once, static.
STYLE: dict[str, tuple[str, Color, float]] = {
    _v.SIM_THETA: ("θ (truth)", (31, 119, 180), 2.0),
    _v.AP_THETA_MEAS: ("θ received (measured)", (174, 199, 232), 1.0),
    _v.AP_THETA_GOAL: ("θ goal", (214, 39, 40), 1.5),
    _v.AP_TRACKING_ERROR: ("θ goal − θ received", (214, 39, 40), 1.5),
    _v.SIM_Q: ("q (truth)", (44, 160, 44), 2.0),
    _v.AP_Q_MEAS: ("q received (measured)", (152, 223, 138), 1.0),
    _v.SIM_ELEVATOR: ("elevator (servo actual)", (31, 119, 180), 2.0),
    _v.AP_ELEVATOR_CMD: ("elevator command (after limits)", (255, 127, 14), 1.5),
    _v.SIM_GUST: ("gust α", (127, 127, 127), 1.0),
    _v.AP_POLICY_RAW: ("policy raw output", (148, 103, 189), 1.0),
    _v.AP_LATENCY: ("decision latency", (140, 86, 75), 1.0),
    _v.AP_MODE_NUMBER: ("mode (0 MANUAL, 5 FBWA, 15 GUIDED)", (23, 190, 207), 2.0),
    _v.AP_ARMED: ("armed (1) / disarmed (0)", (188, 189, 34), 2.0),
}

MODE_VIEW = "Mode (0 MANUAL, 5 FBWA, 15 GUIDED)"
ARMED_VIEW = "Armed (1) / disarmed (0)"

# one colour per policy input and per compared controller (tab10, in order)
PALETTE: tuple[Color, ...] = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))


def obs_style(name: str, index: int) -> tuple[str, Color, float]:
    """Legend name, colour and width of the policy input ``name`` (component ``index``)."""
    return (f"obs[{index}] {name}", PALETTE[index % len(PALETTE)], 1.5)


def series_view(name: str, *paths: str, y_range: tuple[float, float] | None = None
                ) -> rrb.TimeSeriesView:
    axis = None if y_range is None else rrb.ScalarAxis(range=y_range, zoom_lock=True)
    return rrb.TimeSeriesView(name=name, origin="/", contents=[f"/{p}" for p in paths], axis_y=axis)


def default_blueprint(*, gusts: bool = False, policy: bool = True,
                      figures: bool = False, airspeed: bool = False) -> rrb.Blueprint:
    """The layout of a flight: what the pilot sees (pitch, tracking error, pitch rate,
    elevator, mode and arming, latency, events) plus the panels this flight has."""
    left = [
        series_view("Pitch θ: truth, received, goal (deg)", _v.SIM_THETA, _v.AP_THETA_MEAS,
                    _v.AP_THETA_GOAL),
        series_view("Tracking error θ goal − θ (deg)", _v.AP_TRACKING_ERROR),
        series_view("Pitch rate q: truth, received (deg/s)", _v.SIM_Q, _v.AP_Q_MEAS),
        series_view("Elevator: command vs servo (deg)", _v.AP_ELEVATOR_CMD, _v.SIM_ELEVATOR),
    ]
    rows = [3, 2, 2, 2]
    if airspeed:  # a model with air data (VFR_HUD) and a throttle
        left += [series_view("Airspeed: truth, received, goal (m/s)", _v.SIM_AIRSPEED, _v.AP_AIRSPEED_MEAS,
                             _v.AP_AIRSPEED_GOAL),
                 series_view("Throttle: command vs engine (%)", _v.AP_THROTTLE_CMD, _v.SIM_THROTTLE),
                 series_view("Altitude (m), climb (m/s), α (deg)", _v.SIM_ALT, _v.SIM_CLIMB, _v.SIM_ALPHA)]
        rows += [2, 2, 2]
    right: list = [rrb.Horizontal(  # fixed axes: a flat line reads as the state it is
        series_view(MODE_VIEW, _v.AP_MODE_NUMBER, y_range=(-1.0, 16.0)),
        series_view(ARMED_VIEW, _v.AP_ARMED, y_range=(-0.1, 1.1)), column_shares=[3, 2])]
    shares = [1]
    if policy:
        right += [rrb.TimeSeriesView(name="Policy inputs (observation, GUIDED)", origin="/",
                                     contents=[f"/{_v.AP_POLICY_OBS}/**"]),
                  series_view("Policy raw output (-1…1)", _v.AP_POLICY_RAW)]
        shares += [2, 1]
    if gusts:
        right.append(series_view("Gust angle of attack (deg)", _v.SIM_GUST))
        shares.append(1)
    right.append(series_view("Decision latency (ms)", _v.AP_LATENCY))
    right.append(rrb.TextLogView(name="Events and mode", origin="/",
                                 contents=[f"/{_v.EVENTS}/**", f"/{_v.AP_MODE}"]))
    shares += [1, 2]
    if figures:
        right.append(rrb.TextDocumentView(name="Step response", origin="/",
                                          contents=[f"/{_v.FIGURES}/**"]))
        shares.append(2)
    return columns_blueprint(rrb.Vertical(*left, row_shares=rows),
                      rrb.Vertical(*right, row_shares=shares))


def eval_blueprint(controllers: Sequence[str]) -> rrb.Blueprint:
    """eval's layout: the controllers overlaid, one series each, the goal once."""
    def paths(series: str) -> list[str]:
        return [_v.eval_path(c, series) for c in controllers]

    left = rrb.Vertical(
        series_view("Pitch θ: controllers and goal (deg)", _v.EVAL_THETA_GOAL, *paths("theta_deg")),
        series_view("Tracking error θ goal − θ (deg)", *paths("tracking_error_deg")),
        series_view("Elevator command (deg)", *paths("elevator_deg")),
        row_shares=[3, 2, 2])
    right = rrb.Vertical(
        rrb.TextLogView(name="Cases", origin="/", contents=[f"/{_v.EVENTS}/**"]),
        rrb.TextDocumentView(name="Step response", origin="/", contents=[f"/{_v.FIGURES}/**"]),
        row_shares=[1, 2])
    return columns_blueprint(left, right)


def columns_blueprint(*columns: rrb.Vertical, column_shares: Sequence[float] = (3, 2)) -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(*columns, column_shares=list(column_shares)),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=_v.TIMELINE, state="collapsed"),
    )
