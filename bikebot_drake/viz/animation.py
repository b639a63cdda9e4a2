"""3D animation of a run in Drake's Meshcat, exported as one offline HTML file.

    result = run(config=SimulationConfig(scenario="figure8", duration=20.0))
    write_html(result, "out/run.html")          # or: bikebot animate --out run.html
    meshcat = animate(result)                   # or draw into a live Meshcat
    play_live(result, meshcat)                  # a finished run replayed in real time
    run(config=config, observe=LiveView(meshcat, config))  # live while it runs (simulate --meshcat)

The bike is drawn in the plant's frames (README, "Conventions and frames"):
frame N has X forward, Y right and Z down, so the whole scene hangs under
one node rotated by pi about X into Meshcat's Z-up world. The body node is
B itself: the rear contact C2 at (x, y), turned by the yaw about Z, then
rolled about the body's x axis. Under it:
- the rear wheel, rolling without slip (its angle is the distance travelled
  over the display radius);
- the fork, handlebar and front wheel, turned by the steering angle about
  the steering axis, which leans back by the caster ``eps`` and meets the
  ground ``l_t`` (the trail) ahead of the front contact at [l, 0, 0];
- the flywheel at G = [l_b, 0, -h_b], on its gimbal turned by the pivot
  angle about the body's y axis; its spin axis is body-vertical at pivot 0
  (the convention of Eq. (11) and tests/test_lagrangian.py).
The reference path (green) and the path of C2 (blue) are drawn on the
ground. The flywheel's spin (1500 rpm) is not animated: at 30 frames/s it
would only alias.

The model has no wheel size, frame tubes or flywheel radius, so those are
display choices (:class:`BikeGeometry`); the lengths that exist in
BikebotParams (wheelbase, trail, caster, G) are taken from it.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Cylinder, Meshcat, Rgba
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from bikebot_drake.params import BikebotParams, check_positive
from bikebot_drake.plant import STATE_NAMES

ROOT = "/bikebot"
#: Frame N (Z down) in Meshcat's world (Z up): a half turn about X.
_N_IN_WORLD = RigidTransform(RotationMatrix.MakeXRotation(math.pi))
#: Nodes whose transform changes from frame to frame (relative to ROOT).
ANIMATED = ("body", "body/rear_wheel", "body/fork", "body/fork/front_wheel", "body/gyro/gimbal")

_FRAME = Rgba(0.10, 0.35, 0.85, 1.0)
_FORK = Rgba(0.85, 0.15, 0.15, 1.0)
_TYRE = Rgba(0.12, 0.12, 0.12, 1.0)
_SPOKE = Rgba(0.75, 0.75, 0.75, 1.0)
_FLYWHEEL = Rgba(0.95, 0.55, 0.05, 1.0)
_GIMBAL = Rgba(0.45, 0.45, 0.50, 1.0)
_REFERENCE = Rgba(0.10, 0.70, 0.20, 1.0)
_PATH = Rgba(0.15, 0.35, 0.95, 1.0)


@dataclass(frozen=True)
class BikeGeometry:
    """Display sizes in m (the model itself has none of them).

    Args:
        wheel_radius: m.
        wheel_width: m.
        tube: m, square section of the frame tubes.
        head_height: m, height of the handlebar above the ground.
        handlebar_width: m.
        flywheel_radius: m.
        flywheel_thickness: m.
    """

    wheel_radius: float = 0.30
    wheel_width: float = 0.05
    tube: float = 0.045
    head_height: float = 0.95
    handlebar_width: float = 0.60
    flywheel_radius: float = 0.20
    flywheel_thickness: float = 0.05

    def __post_init__(self):
        check_positive(self, vars(self), unit="m")


def steering_axis(p: BikebotParams, geometry: BikeGeometry = BikeGeometry()):
    """The steering axis in B: (head point A at ``head_height`` on the axis,
    unit vector along the axis pointing down to the ground). Positive
    steering turns about it to the right (+Y), like positive yaw about Z."""
    down = np.array([math.sin(p.eps), 0.0, math.cos(p.eps)])
    ground = np.array([p.l + p.l_t, 0.0, 0.0])
    head = ground - down * (geometry.head_height / math.cos(p.eps))
    return head, down


def bike_transforms(p: BikebotParams, state, distance: float = 0.0, geometry: BikeGeometry = BikeGeometry()):
    """Poses of the animated nodes (:data:`ANIMATED`), each relative to its
    parent node, with the body relative to frame N.

    Args:
        p: BikebotParams (wheelbase, trail, caster and G are used).
        state: the plant's state (STATE_NAMES order) or a mapping by name.
        distance: m travelled by C2, for the wheels' rolling angle.
        geometry: display sizes.

    Returns:
        dict node -> RigidTransform.
    """
    s = state if isinstance(state, dict) else dict(zip(STATE_NAMES, np.asarray(state, float), strict=True))
    r = geometry.wheel_radius
    head, down = steering_axis(p, geometry)
    # rolling forward (+x) with z down turns a wheel about -y
    spin = RotationMatrix.MakeYRotation(-distance / r)
    X_NB = RigidTransform(
        RotationMatrix.MakeZRotation(s["yaw"]) @ RotationMatrix.MakeXRotation(s["roll"]),
        [s["x"], s["y"], 0.0],
    )
    return {
        "body": X_NB,
        "body/rear_wheel": RigidTransform(spin, [0.0, 0.0, -r]),
        "body/fork": RigidTransform(RotationMatrix(_angle_axis(s["steer"], down)), head),
        "body/fork/front_wheel": RigidTransform(spin, np.array([p.l, 0.0, -r]) - head),
        "body/gyro/gimbal": RigidTransform(RotationMatrix.MakeYRotation(s["pivot"])),
    }


def animate(
    result,
    *,
    meshcat: Meshcat | None = None,
    fps: float = 30.0,
    geometry: BikeGeometry = BikeGeometry(),
    follow: bool = True,
) -> Meshcat:
    """Draw the bike of ``result`` (a Result) into ``meshcat`` (a
    new one when None) and record its motion as Meshcat's animation, one
    frame each 1/fps s of simulated time (played back in real time).

    The camera frames the bike at its start (:func:`camera_view`); with
    ``follow`` the scene (bike, paths and grid) moves back by the bike's
    displacement in each frame, so the bike stays framed however far the
    path goes, as a camera riding along would see it, and Meshcat's orbit
    controls still turn about the bike. The grid is laid under the whole
    path (:func:`grid_transform`).

    Raises:
        ValueError: fps outside :data:`FPS_RANGE`, or a result with fewer
            than one sample or with non-finite states.
    """
    check_fps(fps)
    t = np.asarray(result.t, float)
    states = np.asarray(result.series["state"], float)
    if t.size < 1 or states.shape != (len(STATE_NAMES), t.size):
        raise ValueError(f"animate: the result needs a state series of shape (9, len(t)), got {states.shape}")
    if not np.all(np.isfinite(states)):
        raise ValueError("animate: the result's state series holds non-finite values")
    p = result.config.params
    meshcat = Meshcat() if meshcat is None else meshcat
    meshcat.Delete(ROOT)
    meshcat.DeleteRecording()  # a recording would otherwise merge with an earlier one
    # N (Z down) into Meshcat's world (Z up): a half turn about X.
    meshcat.SetTransform(ROOT, _N_IN_WORLD)
    _draw_bike(meshcat, p, geometry)
    _draw_paths(meshcat, result.series["reference"][:2], states[:2])

    distance = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(states[0]), np.diff(states[1])))])
    frames = np.arange(int(math.floor((t[-1] - t[0]) * fps + 1e-9)) + 1)
    times = t[0] + frames / fps
    sampled = np.array([np.interp(times, t, row) for row in states])
    along = np.interp(times, t, distance)
    for node, X in bike_transforms(p, sampled[:, 0], along[0], geometry).items():
        meshcat.SetTransform(f"{ROOT}/{node}", X)
    meshcat.StartRecording(frames_per_second=fps, set_visualizations_while_recording=False)
    recording = meshcat.get_mutable_recording()
    grid = grid_transform(states[:2])
    for k in frames:
        for node, X in bike_transforms(p, sampled[:, k], along[k], geometry).items():
            recording.SetTransform(int(k), f"{ROOT}/{node}", X)
        if follow:  # the scene moves back by the bike's displacement (see camera_shift)
            shift = camera_shift(sampled[:2], k)
            recording.SetTransform(int(k), ROOT, shift.inverse() @ _N_IN_WORLD)
            recording.SetTransform(int(k), "/Grid", RigidTransform(grid[:3, 3] - shift.translation()))
    meshcat.StopRecording()
    meshcat.PublishRecording()
    _aim_camera(meshcat, states[:2], float(states[STATE_NAMES.index("yaw"), 0]), geometry)
    return meshcat


def camera_shift(xy, k: int) -> RigidTransform:
    """The bike's displacement from its start at frame ``k``, in Meshcat's
    world (N's Y right is its -y), as a translation. (Meshcat's orbit
    controls keep their target when the camera node moves, so the scene
    moves instead.)"""
    xy = np.asarray(xy, float)
    return RigidTransform([xy[0, k] - xy[0, 0], -(xy[1, k] - xy[1, 0]), 0.0])


def check_fps(fps: float) -> None:
    """Raise ValueError unless ``fps`` lies in :data:`FPS_RANGE` (a frame
    rate of 1e6 would write a page of gigabytes, slowly)."""
    lo, hi = FPS_RANGE
    if not (math.isfinite(fps) and lo <= fps <= hi):
        raise ValueError(f"fps must be between {lo:g} and {hi:g} frames/s, got {fps:g}")


def play_live(
    result,
    meshcat: Meshcat,
    *,
    fps: float = 30.0,
    rate: float = 1.0,
    geometry: BikeGeometry = BikeGeometry(),
    clock=time.monotonic,
    sleep=time.sleep,
) -> int:
    """Show ``result`` in ``meshcat``'s open browsers as it happened: the
    bike and paths drawn, then each frame sent when it is due on the wall
    clock (``rate`` s of motion per s; 1 is real time), with the camera and
    scene framing of :func:`animate`. Frames that are already late are
    skipped, so a slow browser does not stretch the show. Call
    :func:`animate` afterwards to leave the recording for replay.

    Returns:
        The number of frames sent.

    Raises:
        ValueError: fps outside :data:`FPS_RANGE`, or rate not > 0.
    """
    check_fps(fps)
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"play_live: rate must be > 0 (s of motion per s), got {rate!r}")
    t = np.asarray(result.t, float)
    states = np.asarray(result.series["state"], float)
    p = result.config.params
    meshcat.Delete(ROOT)
    meshcat.SetTransform(ROOT, _N_IN_WORLD)
    _draw_bike(meshcat, p, geometry)
    _draw_paths(meshcat, result.series["reference"][:2], states[:2])
    _aim_camera(meshcat, states[:2], float(states[STATE_NAMES.index("yaw"), 0]), geometry)
    grid = grid_transform(states[:2])
    distance = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(states[0]), np.diff(states[1])))])
    times = t[0] + np.arange(int(math.floor((t[-1] - t[0]) * fps + 1e-9)) + 1) / fps
    start, sent = clock(), 0
    for k, time_k in enumerate(times):
        due = start + (time_k - t[0]) / rate
        now = clock()
        if now > due + 1.0 / fps and k < len(times) - 1:
            continue  # late: the next frame is already due
        if due > now:
            sleep(due - now)
        x = np.array([np.interp(time_k, t, row) for row in states])
        _send_frame(meshcat, p, x, float(np.interp(time_k, t, distance)), states[:2, 0], grid, geometry)
        sent += 1
    return sent


def _send_frame(meshcat, p, x, distance: float, start_xy, grid, geometry: BikeGeometry) -> None:
    """One frame to the open browsers: the bike at state ``x``, and the
    scene moved back by its displacement from ``start_xy`` (as animate's
    ``follow``)."""
    for node, X in bike_transforms(p, x, distance, geometry).items():
        meshcat.SetTransform(f"{ROOT}/{node}", X)
    shift = RigidTransform([x[0] - start_xy[0], -(x[1] - start_xy[1]), 0.0])
    meshcat.SetTransform(ROOT, shift.inverse() @ _N_IN_WORLD)
    meshcat.SetTransform("/Grid", RigidTransform(grid[:3, 3] - shift.translation()))


class LiveView:
    """A run shown in a live Meshcat while it is simulated
    (``bikebot simulate --meshcat``): the bike and the reference path are
    drawn at once, the camera framed on the reference; then
    ``view(t, x)``, called after each integrator step with the plant's
    state (``run(config=..., observe=view)``), holds the simulation back
    to ``rate`` s of motion per wall second (1 is real time) and sends a
    frame when one is due at ``fps``. Follow it with :func:`animate` to
    leave the recording for replay.

    Raises:
        ValueError: fps outside :data:`FPS_RANGE`, or rate not > 0.
    """

    def __init__(self, meshcat, config, *, fps: float = 30.0, rate: float = 1.0,
                 geometry: BikeGeometry = BikeGeometry(), clock=time.monotonic,
                 sleep=time.sleep):  # fmt: skip
        check_fps(fps)
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"LiveView: rate must be > 0 (s of motion per s), got {rate!r}")
        self.meshcat, self.params, self.geometry = meshcat, config.params, geometry
        self.fps, self.rate, self.clock, self.sleep = fps, rate, clock, sleep
        x0 = np.asarray(config.initial_state(), float)
        self.start_xy = x0[:2]
        ts = np.linspace(0.0, config.duration, max(2, int(config.duration * 20) + 1))
        reference = np.asarray(config.trajectory().position(ts), float).reshape(2, -1)
        extent = np.hstack([reference, x0[:2, None]])  # a stationary bike has no path of its own
        meshcat.Delete(ROOT)
        meshcat.SetTransform(ROOT, _N_IN_WORLD)
        _draw_bike(meshcat, self.params, geometry)
        z = np.full(reference.shape[1], -0.005)  # a few mm above the ground, as _draw_paths
        meshcat.SetLine(f"{ROOT}/reference", np.vstack([reference, z]), 3.0, _REFERENCE)
        _aim_camera(meshcat, extent, float(x0[STATE_NAMES.index("yaw")]), geometry)
        self.grid = grid_transform(extent)
        self.start_wall = self.t0 = self.last_xy = None
        self.distance, self.next_frame, self.sent = 0.0, 0.0, 0

    def __call__(self, t: float, x) -> None:
        x = np.asarray(x, float)
        if self.start_wall is None:
            self.start_wall, self.t0, self.last_xy = self.clock(), t, x[:2]
            self.next_frame = t
        self.distance += float(np.hypot(*(x[:2] - self.last_xy)))
        self.last_xy = x[:2]
        wait = self.start_wall + (t - self.t0) / self.rate - self.clock()
        if wait > 0:
            self.sleep(wait)  # the simulation runs ahead of the wall clock: hold it back
        if t >= self.next_frame:
            _send_frame(self.meshcat, self.params, x, self.distance, self.start_xy, self.grid, self.geometry)
            self.sent += 1
            self.next_frame = t + 1.0 / self.fps


def write_html(result, path, *, fps: float = 30.0, geometry: BikeGeometry = BikeGeometry()) -> Path:
    """Animate ``result`` and write Meshcat's StaticHtml to ``path``: one
    file with the viewer's JavaScript inlined, which plays offline.

    Returns:
        The path written.
    """
    meshcat = animate(result, fps=fps, geometry=geometry)
    html = meshcat.StaticHtml()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(html)
    return path


def network_references(html: str) -> list[str]:
    """The ``src``/``href`` attributes of <script>, <link> and <img> tags that
    point at the network (http, https or protocol-relative). The viewer's
    inlined JavaScript mentions some URLs in its code (WebXR controller
    profiles, loaded only in VR); those are not tags and are not listed."""
    tags = re.findall(r"<(?:script|link|img)\b[^>]*>", html, flags=re.IGNORECASE)
    refs = []
    for tag in tags:
        for url in re.findall(r"""\b(?:src|href)\s*=\s*["']([^"']+)["']""", tag, flags=re.IGNORECASE):
            if re.match(r"(?:https?:)?//", url):
                refs.append(url)
    return refs


# -- drawing -----------------------------------------------------------------
def _angle_axis(angle: float, axis) -> np.ndarray:
    """Rotation matrix of ``angle`` rad about the unit vector ``axis``."""
    k = np.asarray(axis, float)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _segment(meshcat, path, a, b, width, rgba):
    """A box of square section ``width`` from point a to point b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    length = float(np.linalg.norm(d))
    pitch = math.atan2(-d[2], math.hypot(d[0], d[1]))
    yaw = math.atan2(d[1], d[0])
    meshcat.SetObject(path, Box(length, width, width), rgba)
    meshcat.SetTransform(path, RigidTransform(RollPitchYaw(0.0, pitch, yaw), (a + b) / 2))


def _wheel(meshcat, path, g: BikeGeometry):
    # Meshcat's cylinder lies along its z axis; a wheel's axle is body y.
    meshcat.SetObject(f"{path}/tyre", Cylinder(g.wheel_radius, g.wheel_width), _TYRE)
    meshcat.SetTransform(f"{path}/tyre", RigidTransform(RotationMatrix.MakeXRotation(math.pi / 2)))
    for i, angle in enumerate((0.0, math.pi / 2)):
        spoke = f"{path}/spoke{i}"
        meshcat.SetObject(spoke, Box(2 * g.wheel_radius * 0.96, g.wheel_width * 1.6, 0.02), _SPOKE)
        meshcat.SetTransform(spoke, RigidTransform(RotationMatrix.MakeYRotation(angle)))


def _draw_bike(meshcat, p: BikebotParams, g: BikeGeometry):
    body = f"{ROOT}/body"
    r = g.wheel_radius
    head, down = steering_axis(p, g)
    rear_hub = np.array([0.0, 0.0, -r])
    # An open frame around G, so that no tube hides the flywheel there.
    crank = np.array([0.55 * p.l, 0.0, -0.9 * r])
    seat = np.array([0.0, 0.0, -(g.head_height - 0.05)])
    head_low = head + down * 0.18
    for name, a, b in (
        ("chain_stay", rear_hub, crank),
        ("seat_post", rear_hub, seat),
        ("top_tube", seat, head),
        ("down_tube", crank, head_low),
    ):
        _segment(meshcat, f"{body}/frame/{name}", a, b, g.tube, _FRAME)
    _wheel(meshcat, f"{body}/rear_wheel", g)
    fork = f"{body}/fork"
    front_hub = np.array([p.l, 0.0, -r]) - head
    _segment(meshcat, f"{fork}/stem", np.zeros(3), front_hub, g.tube, _FORK)
    meshcat.SetObject(f"{fork}/handlebar", Box(g.tube, g.handlebar_width, g.tube), _FORK)
    _wheel(meshcat, f"{fork}/front_wheel", g)
    # The gyrobalancer at G: a fixed axle along body y, the gimbal and the
    # flywheel turning on it.
    gyro = f"{body}/gyro"
    meshcat.SetTransform(gyro, RigidTransform([p.l_b, 0.0, -p.h_b]))
    meshcat.SetObject(f"{gyro}/axle", Cylinder(0.015, 2.4 * g.flywheel_radius), _GIMBAL)
    meshcat.SetTransform(f"{gyro}/axle", RigidTransform(RotationMatrix.MakeXRotation(math.pi / 2)))
    meshcat.SetObject(f"{gyro}/gimbal/flywheel", Cylinder(g.flywheel_radius, g.flywheel_thickness), _FLYWHEEL)
    meshcat.SetObject(f"{gyro}/gimbal/spin_axis", Cylinder(0.012, 2.2 * g.flywheel_thickness + 0.1), _GIMBAL)


def _draw_paths(meshcat, reference_xy, actual_xy):
    # a few mm above the ground (Z is down in N) so the grid does not hide them
    for name, xy, rgba in (("reference", reference_xy, _REFERENCE), ("path", actual_xy, _PATH)):
        xy = np.asarray(xy, float)
        z = np.full(xy.shape[1], -0.005 if name == "reference" else -0.01)
        meshcat.SetLine(f"{ROOT}/{name}", np.vstack([xy, z]), 3.0, rgba)


#: Meshcat's default perspective camera: vertical field of view, deg.
CAMERA_FOV_DEG = 75.0
#: The bike's height (handlebar over the ground) as a share of the view's height.
BIKE_VIEW_SHARE = 0.2
#: The camera looks down at the bike from this elevation, deg, and from this
#: angle off straight behind it (to its left), deg: a three-quarter view.
CAMERA_ELEVATION_DEG = 20.0
CAMERA_AZIMUTH_DEG = 35.0
#: Meshcat's ground grid is a 20 m square about the origin.
GRID_SIZE_M = 20.0
#: Accepted animation rates, frames per s (at 240 a 60 s run is already a 30 MB page).
FPS_RANGE = (1.0, 240.0)


def camera_view(xy, heading: float, geometry: BikeGeometry = BikeGeometry()):
    """Camera position and target, in Meshcat's world (x forward, y left,
    z up, m), that frame the bike at its start.

    The target is the middle of the bike at the first point of ``xy``; the
    camera sits at the distance where the bike's height is
    :data:`BIKE_VIEW_SHARE` of the view's height (Meshcat's
    :data:`CAMERA_FOV_DEG`), behind and to the left of the bike, looking
    toward the middle of the path (along ``heading`` when the path is no
    longer than the bike), so the path lies ahead of the bike in the view.

    Args:
        xy: (2, n) path of C2 in frame N (X forward, Y right), m.
        heading: rad, the bike's yaw at the start (in N).
        geometry: display sizes (``head_height`` is the bike's height).

    Returns:
        (camera, target): two 3-vectors, m.
    """
    xy = np.asarray(xy, float)
    start = np.array([xy[0, 0], -xy[1, 0]])  # N's Y right is Meshcat's -y
    middle = (xy.min(axis=1) + xy.max(axis=1)) / 2
    ahead = np.array([middle[0], -middle[1]]) - start
    if np.hypot(*ahead) < geometry.head_height:
        ahead = np.array([math.cos(heading), -math.sin(heading)])
    ahead = ahead / np.hypot(*ahead)
    az = math.radians(CAMERA_AZIMUTH_DEG)  # turn "behind" toward the bike's left (+y)
    back = -np.array(
        [
            ahead[0] * math.cos(az) + ahead[1] * math.sin(az),
            -ahead[0] * math.sin(az) + ahead[1] * math.cos(az),
        ]
    )
    height = geometry.head_height
    distance = height / (2.0 * math.tan(math.radians(CAMERA_FOV_DEG) / 2) * BIKE_VIEW_SHARE)
    el = math.radians(CAMERA_ELEVATION_DEG)
    target = np.array([*start, height / 2])
    camera = target + distance * np.array([*(math.cos(el) * back), math.sin(el)])
    return camera, target


def grid_transform(xy, margin: float = 2.0) -> np.ndarray:
    """4x4 transform of Meshcat's /Grid that centres it on the path and
    scales it (never below its own 20 m) to cover the path with ``margin`` m
    to spare on each side."""
    xy = np.asarray(xy, float)
    lo, hi = xy.min(axis=1), xy.max(axis=1)
    scale = max(1.0, (float(np.max(hi - lo)) + 2 * margin) / GRID_SIZE_M)
    X = np.diag([scale, scale, 1.0, 1.0])
    X[:2, 3] = [(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2]
    return X


def _aim_camera(meshcat, xy, heading: float, geometry: BikeGeometry):
    """Frame the bike (:func:`camera_view`) and lay the grid under the whole path."""
    meshcat.SetTransform("/Grid", grid_transform(xy))
    meshcat.SetProperty("/Axes", "visible", False)  # the world triad at the origin: clutter here
    meshcat.SetCameraPose(*camera_view(xy, heading, geometry))
