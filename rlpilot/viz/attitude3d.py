"""The 6-DOF aircraft in Rerun's 3-D view (imports rerun): the body with its attitude, the
flown path and the target attitude as a ghost.

Frames, stated once and logged as ``ViewCoordinates`` (static):

- ``world`` is NED, north-east-down, metres from the start: x north, y east, z down
  (``ViewCoordinates.FRD``: Rerun's "forward" is north, so the viewer's up is −z);
- the body frame (``world/aircraft/body``, ``world/aircraft/ghost``) is FRD: x forward
  (nose), y right (right wing), z down, origin at the c.g.

Entities (paths in :data:`ENTITIES`):

- ``world/aircraft``: ``Transform3D`` translation (north, east, −alt) of the c.g. and the
  yaw rotation R_z(ψ): the heading frame (sitl);
- ``world/aircraft/body``: ``Transform3D`` rotation R_y(θ) R_x(φ), so that body → NED is
  the ZYX Euler rotation R_z(ψ) R_y(θ) R_x(φ) (ψ about z, then θ about y, then φ about x),
  and the aircraft's shape (``Boxes3D``, solid, static; sized from the span and the chord)
  (sitl);
- ``world/aircraft/ghost``: the same shape as a wireframe in another colour, rotated by the
  goal roll and pitch, R_y(θ_goal) R_x(φ_goal) (autopilot). A child of the heading frame, it
  sits exactly on the aircraft's c.g. with the aircraft's yaw as the sitl flies them, without
  the autopilot converting GLOBAL_POSITION_INT (a rounding of lat/lon would put it metres off
  a 15 m aircraft);
- ``world/aircraft/marker``: a point at the c.g. (static), what the whole-track view shows of
  the aircraft at a kilometre's scale;
- ``world/path``: the flown track (``LineStrips3D``), one two-point segment per
  :attr:`Pose3D.path_every` frames (sitl); the 3-D views show every segment up to the time
  cursor (their visible time range starts at −∞).

Per-frame cost: floats appended to lists; the buffered frames go to rerun as columns
(``Transform3D.columns``, ``LineStrips3D.columns``) with the recorder's other series.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from rlpilot import viz as _v

WORLD = "world"
AIRCRAFT = "world/aircraft"  # translation (NED, from the start) and yaw: the heading frame
BODY = "world/aircraft/body"  # rotation pitch, roll (in the heading frame), and the solid shape
GHOST = "world/aircraft/ghost"  # rotation goal pitch, goal roll; the wireframe shape
MARKER = "world/aircraft/marker"  # a point at the c.g. (the track view's aircraft)
PATH = "world/path"  # the flown track, segments
ENTITIES = (WORLD, AIRCRAFT, BODY, GHOST, MARKER, PATH)

#: colours: fuselage and tail, left wing (port, red as its navigation light), right wing
#: (starboard, green), the ghost (translucent orange), the path
FUSELAGE_RGB = (200, 200, 210)
LEFT_RGB = (214, 39, 40)
RIGHT_RGB = (44, 160, 44)
GHOST_RGBA = (255, 127, 14, 170)
PATH_RGB = (31, 119, 180)

DEFAULT_SPAN_M = 15.47  # the seed aircraft's (rlpilot/data/aircraft.toml [airframe] span_m)
DEFAULT_CHORD_M = 1.211  # its mean aerodynamic chord


def quaternion_zyx(phi_rad, theta_rad, psi_rad) -> np.ndarray:
    """The rotation body → NED of ZYX Euler angles as quaternions ``(x, y, z, w)`` (Rerun's
    order), one row per angle triple: q = q_z(ψ) · q_y(θ) · q_x(φ)."""
    hp = 0.5 * np.asarray(phi_rad, dtype=np.float64)
    ht = 0.5 * np.asarray(theta_rad, dtype=np.float64)
    hs = 0.5 * np.asarray(psi_rad, dtype=np.float64)
    cp, sp, ct, st, cs, ss = np.cos(hp), np.sin(hp), np.cos(ht), np.sin(ht), np.cos(hs), np.sin(hs)
    w = cp * ct * cs + sp * st * ss
    x = sp * ct * cs - cp * st * ss
    y = cp * st * cs + sp * ct * ss
    z = cp * ct * ss - sp * st * cs
    return np.stack([x, y, z, w], axis=-1)


def rotation_matrix_zyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """R = R_z(ψ) R_y(θ) R_x(φ), body → NED (for checks: a body vector's NED components)."""
    c, s = math.cos, math.sin
    rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]])
    rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    return rz @ ry @ rx


def aircraft_boxes(span_m: float = DEFAULT_SPAN_M, chord_m: float = DEFAULT_CHORD_M
                   ) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int, int]]]:
    """(centers, half_sizes, colours) of the aircraft as boxes in the body frame (FRD): the
    fuselage, the left and right wing, the horizontal tail and the fin.

    aircraft.toml has the span and the chord, not the length: the fuselage is taken as
    ``max(0.5 · span, 6 · chord)`` long (the seed: 7.7 m), c.g. at 35 % of it from the nose;
    the tail's span 30 % of the wing's, the fin 12 % of the span high."""
    b, c = float(span_m), float(chord_m)
    if not (b > 0 and c > 0 and math.isfinite(b) and math.isfinite(c)):
        raise ValueError(f"expected a span and a chord > 0 m, got {span_m!r}, {chord_m!r}")
    length = max(0.5 * b, 6.0 * c)
    nose, tail = 0.35 * length, -0.65 * length
    fus = 0.06 * length  # the fuselage's half width and height
    wing_t = 0.06 * c
    tail_x = tail + 0.35 * c
    centers = np.array([
        [0.5 * (nose + tail), 0.0, 0.0],                       # fuselage
        [0.0, -0.25 * b - 0.5 * fus, -fus],                    # left wing (high wing, top of the fuselage)
        [0.0, 0.25 * b + 0.5 * fus, -fus],                     # right wing
        [tail_x, 0.0, 0.0],                                    # horizontal tail
        [tail_x, 0.0, -fus - 0.06 * b],                        # fin (up: −z)
    ])
    half = np.array([
        [0.5 * (nose - tail), fus, fus],
        [0.5 * c, 0.25 * b - 0.5 * fus, wing_t],
        [0.5 * c, 0.25 * b - 0.5 * fus, wing_t],
        [0.35 * c, 0.15 * b, wing_t],
        [0.35 * c, wing_t, 0.06 * b],
    ])
    colors = [FUSELAGE_RGB, LEFT_RGB, RIGHT_RGB, FUSELAGE_RGB, FUSELAGE_RGB]
    return centers, half, colors


def log_static_world(stream: rr.RecordingStream) -> None:
    """The frames (module docstring), static; both processes log them (the same values)."""
    stream.log(WORLD, rr.ViewCoordinates.FRD, static=True)  # NED
    stream.log(PATH, rr.LineStrips3D.from_fields(colors=[PATH_RGB], radii=[-2.0]), static=True)  # 2 ui points


def log_body_shape(stream: rr.RecordingStream, span_m: float = DEFAULT_SPAN_M,
                   chord_m: float = DEFAULT_CHORD_M) -> None:
    centers, half, colors = aircraft_boxes(span_m, chord_m)
    stream.log(BODY, rr.Boxes3D(centers=centers, half_sizes=half, colors=colors,
                                fill_mode=rr.components.FillMode.Solid), static=True)
    stream.log(MARKER, rr.Points3D([[0.0, 0.0, 0.0]], colors=[GHOST_RGBA[:3]], radii=[-5.0]), static=True)


def log_ghost_shape(stream: rr.RecordingStream, span_m: float = DEFAULT_SPAN_M,
                    chord_m: float = DEFAULT_CHORD_M) -> None:
    centers, half, _ = aircraft_boxes(span_m, chord_m)
    stream.log(GHOST, rr.Boxes3D(centers=centers, half_sizes=half, colors=[GHOST_RGBA], radii=[0.06],
                                 fill_mode=rr.components.FillMode.MajorWireframe), static=True)


def _time_columns(times: list[float], walls: list[float]) -> list[rr.TimeColumn]:
    ns = np.rint(np.asarray(times, dtype=np.float64) * 1e9).astype(np.int64).view("m8[ns]")
    cols = [rr.TimeColumn(_v.TIMELINE, duration=ns)]
    if len(walls) == len(times):
        cols.append(rr.TimeColumn(_v.WALL_TIMELINE, timestamp=np.asarray(walls, dtype=np.float64)))
    return cols


class Pose3D:
    """The sitl's buffered body poses and path (a recorder group: ``send(stream)``).

    :meth:`add` takes one frame (SI, NED); every ``path_every``-th frame also extends the
    path by one segment from the previous path point.
    """

    __slots__ = ("times", "walls", "values", "path_every", "_n", "_last", "_seg_t", "_seg_w",
                 "_segs")

    def __init__(self, path_every: int = 5) -> None:
        if int(path_every) < 1:
            raise ValueError(f"expected path_every >= 1 frame, got {path_every!r}")
        self.path_every = int(path_every)
        self.times: list[float] = []
        self.walls: list[float] = []
        self.values: tuple[list[float], ...] = tuple([] for _ in range(6))  # φ θ ψ n e alt
        self._n = 0
        self._last: tuple[float, float, float] | None = None
        self._seg_t: list[float] = []
        self._seg_w: list[float] = []
        self._segs: list[tuple[tuple[float, float, float], tuple[float, float, float]]] = []

    def add(self, t_s: float, wall_s: float | None, phi: float, theta: float, psi: float,
            north_m: float, east_m: float, alt_m: float) -> None:
        self.times.append(t_s)
        if wall_s is not None:
            self.walls.append(wall_s)
        a, b, c, n, e, h = self.values
        a.append(phi)
        b.append(theta)
        c.append(psi)
        n.append(north_m)
        e.append(east_m)
        h.append(alt_m)
        if self._n % self.path_every == 0:
            p = (float(north_m), float(east_m), -float(alt_m))
            if self._last is not None:
                self._seg_t.append(t_s)
                if wall_s is not None:
                    self._seg_w.append(wall_s)
                self._segs.append((self._last, p))
            self._last = p
        self._n += 1

    def send(self, stream: rr.RecordingStream) -> None:
        if self.times:
            idx = _time_columns(self.times, self.walls)
            phi, theta, psi, n, e, h = (np.asarray(v, dtype=np.float64) for v in self.values)
            zero = np.zeros_like(phi)
            stream.send_columns(AIRCRAFT, indexes=idx, columns=rr.Transform3D.columns(
                translation=np.column_stack([n, e, -h]), quaternion=quaternion_zyx(zero, zero, psi)))
            stream.send_columns(BODY, indexes=idx, columns=rr.Transform3D.columns(
                quaternion=quaternion_zyx(phi, theta, zero)))
            self.times, self.walls = [], []
            self.values = tuple([] for _ in range(6))
        if self._segs:
            stream.send_columns(PATH, indexes=_time_columns(self._seg_t, self._seg_w),
                                columns=rr.LineStrips3D.columns(
                                    strips=np.asarray(self._segs, dtype=np.float32)))
            self._seg_t, self._seg_w, self._segs = [], [], []


class Ghost3D:
    """The autopilot's buffered target attitude (a recorder group: ``send(stream)``): goal
    roll and pitch in the aircraft's heading frame (its yaw is the parent's, as flown)."""

    __slots__ = ("times", "walls", "values")

    def __init__(self) -> None:
        self.times: list[float] = []
        self.walls: list[float] = []
        self.values: tuple[list[float], ...] = ([], [])

    def add(self, t_s: float, wall_s: float | None, phi_goal: float, theta_goal: float) -> None:
        self.times.append(t_s)
        if wall_s is not None:
            self.walls.append(wall_s)
        a, b = self.values
        a.append(phi_goal)
        b.append(theta_goal)

    def send(self, stream: rr.RecordingStream) -> None:
        if not self.times:
            return
        phi, theta = (np.asarray(v, dtype=np.float64) for v in self.values)
        q = quaternion_zyx(phi, theta, np.zeros_like(phi))
        stream.send_columns(GHOST, indexes=_time_columns(self.times, self.walls),
                            columns=rr.Transform3D.columns(quaternion=q))
        self.times, self.walls = [], []
        self.values = ([], [])


# -- layout ------------------------------------------------------------------------------------

#: the chase camera, in NED metres from the aircraft: behind, to the left and above it
CHASE_EYE = (-21.0, -4.0, -6.5)


def _all_history() -> rrb.VisibleTimeRange:
    return rrb.VisibleTimeRange(_v.TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                end=rrb.TimeRangeBoundary.cursor_relative())


def chase_view(name: str = "Attitude: aircraft, target ghost (orange), path") -> rrb.Spatial3DView:
    """The 3-D view that follows the aircraft from behind (origin ``world/aircraft``, the
    heading frame: the horizon stays level, the body rolls and pitches, the ghost shows the goal)."""
    return rrb.Spatial3DView(
        name=name, origin=f"/{AIRCRAFT}", contents=[f"/{WORLD}/**", f"- /{MARKER}"], time_ranges=[_all_history()],
        eye_controls=rrb.EyeControls3D(position=CHASE_EYE, look_target=(0.0, 0.0, 0.0), eye_up=(0.0, 0.0, -1.0)),
        line_grid=rrb.LineGrid3D(visible=True, spacing=10.0),
        background=(24, 26, 32))


def track_view(name: str = "Flight path (north, east, altitude)") -> rrb.Spatial3DView:
    """The whole track from the start (origin ``world``)."""
    return rrb.Spatial3DView(name=name, origin=f"/{WORLD}", contents=[f"/{WORLD}/**"],
                             time_ranges=[_all_history()], line_grid=rrb.LineGrid3D(visible=True, spacing=100.0),
                             background=(24, 26, 32))


def views_3d(row_shares: Sequence[float] = (3, 2)) -> rrb.Vertical:
    """The chase view over the track view."""
    return rrb.Vertical(chase_view(), track_view(), row_shares=list(row_shares))
