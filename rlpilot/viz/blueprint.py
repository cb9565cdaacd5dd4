"""The Rerun layout as code: the series' names, colours and widths, and the blueprint sent
with every recording (imports rerun)."""

from __future__ import annotations

import rerun.blueprint as rrb

from rlpilot import viz as _v

# name, colour (RGB) and width of each scalar series; logged once, static.
STYLE: dict[str, tuple[str, tuple[int, int, int], float]] = {
    _v.SIM_THETA: ("θ (truth)", (31, 119, 180), 2.0),
    _v.AP_THETA_GOAL: ("θ goal", (214, 39, 40), 1.5),
    _v.SIM_Q: ("q (truth)", (44, 160, 44), 2.0),
    _v.SIM_ELEVATOR: ("elevator (servo actual)", (31, 119, 180), 2.0),
    _v.AP_ELEVATOR_CMD: ("elevator command (after limits)", (255, 127, 14), 1.5),
    _v.SIM_GUST: ("gust α", (127, 127, 127), 1.0),
    _v.AP_POLICY_RAW: ("policy raw output", (148, 103, 189), 1.0),
    _v.AP_LATENCY: ("decision latency", (140, 86, 75), 1.0),
}


def default_blueprint() -> rrb.Blueprint:
    """The layout sent with every recording: pitch, pitch rate, elevator, latency, events."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.TimeSeriesView(name="Pitch θ and θ goal (deg)", origin="/",
                                   contents=[f"/{_v.SIM_THETA}", f"/{_v.AP_THETA_GOAL}"]),
                rrb.TimeSeriesView(name="Pitch rate q (deg/s)", origin="/",
                                   contents=[f"/{_v.SIM_Q}"]),
                rrb.TimeSeriesView(name="Elevator: command vs servo (deg)", origin="/",
                                   contents=[f"/{_v.AP_ELEVATOR_CMD}", f"/{_v.SIM_ELEVATOR}"]),
                row_shares=[3, 2, 2],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="Decision latency (ms)", origin="/",
                                   contents=[f"/{_v.AP_LATENCY}"]),
                rrb.TimeSeriesView(name="Policy raw output (-1…1)", origin="/",
                                   contents=[f"/{_v.AP_POLICY_RAW}"]),
                rrb.TimeSeriesView(name="Gust angle of attack (deg)", origin="/",
                                   contents=[f"/{_v.SIM_GUST}"]),
                rrb.TextLogView(name="Events and mode", origin="/",
                                contents=[f"/{_v.EVENTS}/**", f"/{_v.AP_MODE}"]),
                rrb.TextDocumentView(name="Step response", origin="/",
                                     contents=[f"/{_v.FIGURES}"]),
                row_shares=[1, 1, 1, 2, 2],
            ),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=_v.TIMELINE, state="collapsed"),
    )
