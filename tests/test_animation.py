"""The 3D animation: the bike's poses follow the plant's conventions, and the
exported HTML plays offline in headless Chromium (rendered pixels, no
console errors)."""

import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from pydrake.math import RigidTransform

from bikebot_drake.cli import main
from bikebot_drake.loop import run as loop
from bikebot_drake.loop.run import Result
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import STATE_NAMES
from bikebot_drake.plant import equations as eq
from bikebot_drake.simulation import SimulationConfig
from bikebot_drake.viz import animation as an

P = BikebotParams()
G = an.BikeGeometry()


def _state(**values):
    return {name: values.get(name, 0.0) for name in STATE_NAMES}


def _world(poses, *nodes):
    """X_N_node composed along the chain of parent nodes."""
    X = RigidTransform()
    for node in nodes:
        X = X @ poses[node]
    return X


@pytest.fixture(scope="module")
def run():
    return loop.run(config=SimulationConfig(scenario="circle", radius=4.0, duration=2.0, transient=0.0))


@pytest.mark.parametrize("yaw, roll", [(0.0, 0.0), (0.7, 0.25), (-2.0, -0.4)])
def test_rear_wheel_touches_the_ground_at_c2_and_g_sits_where_the_plant_puts_it(yaw, roll):
    poses = an.bike_transforms(P, _state(x=1.5, y=-2.0, yaw=yaw, roll=roll), distance=0.37)
    wheel = _world(poses, "body", "body/rear_wheel")
    # the rim point below the hub in the wheel's plane, whatever the wheel's spin
    # angle, is the one on the body's z axis: undo the spin to find it
    spin = poses["body/rear_wheel"].rotation()
    bottom = wheel @ (spin.inverse() @ np.array([0.0, 0.0, G.wheel_radius]))
    np.testing.assert_allclose(bottom, [1.5, -2.0, 0.0], atol=1e-12)
    # G at [l_b, 0, -h_b] in B: height h_b cos(roll), and positive roll leans
    # right (+Y at yaw 0), written here without the body's rotation matrix
    G_N = poses["body"] @ np.array([P.l_b, 0.0, -P.h_b])
    ahead = np.array([math.cos(yaw), math.sin(yaw)])
    right = np.array([-math.sin(yaw), math.cos(yaw)])
    np.testing.assert_allclose(
        G_N,
        [*(np.array([1.5, -2.0]) + P.l_b * ahead + P.h_b * math.sin(roll) * right), -P.h_b * math.cos(roll)],
    )


@pytest.mark.parametrize("steer", [-0.5, -0.1, 0.2, 0.6])
def test_front_wheel_points_where_eq1_steers(steer):
    # Upright, the front wheel rolls along the horizontal line of its plane
    # (axle x vertical), at heading theta; the kinematic bicycle then yaws at
    # v tan(theta) / l, and Eq. (1) gives the same rate.
    poses = an.bike_transforms(P, _state(steer=steer))
    X = _world(poses, "body", "body/fork", "body/fork/front_wheel")  # held: rotation() is a view
    rolling = np.cross(X.rotation().matrix()[:, 1], [0.0, 0.0, 1.0])
    theta = math.atan2(rolling[1], rolling[0])
    v = 2.0
    assert v * math.tan(theta) / P.l == pytest.approx(float(eq.yaw_rate(P, v, steer, 0.0)), rel=1e-12)
    assert np.sign(theta) == np.sign(steer)  # positive steering turns right (+Y)
    # the fork turns about the steering axis: the head point does not move
    head, _ = an.steering_axis(P, G)
    np.testing.assert_allclose(_world(poses, "body", "body/fork").translation(), head, atol=1e-12)


@pytest.mark.parametrize("pivot", [-1.2, 0.0, 0.5])
def test_flywheel_spin_axis_turns_with_the_pivot_about_body_y(pivot):
    poses = an.bike_transforms(P, _state(pivot=pivot, roll=0.3))
    axis_B = poses["body/gyro/gimbal"].rotation().col(2)
    # body-vertical (z) at pivot 0, tipped toward +x for a positive pivot
    # (tests/test_lagrangian.py's gimbal, Ry(phi_w))
    np.testing.assert_allclose(axis_B, [math.sin(pivot), 0.0, math.cos(pivot)], atol=1e-12)


def test_html_is_self_contained_and_holds_every_animated_node(run, tmp_path):
    path = an.write_html(run, tmp_path / "run.html", fps=20.0)
    html = path.read_text()
    assert an.network_references(html) == []
    assert not re.search(r"<script[^>]*\bsrc=", html), "scripts must be inlined"
    # the scene and its animation are embedded (msgpack) in the page: a longer
    # run makes a larger file, by about the frames it adds
    longer = an.write_html(run, tmp_path / "longer.html", fps=40.0).stat().st_size
    extra_frames = (40.0 - 20.0) * run.t[-1]
    assert longer - path.stat().st_size > extra_frames * len(an.ANIMATED) * 7 * 4  # 7 float32 a pose


def test_network_references_finds_remote_tags():
    html = '<script src="https://cdn.example/x.js"></script><link href="//cdn/y.css"><script src="local.js">'
    assert an.network_references(html) == ["https://cdn.example/x.js", "//cdn/y.css"]


def test_bad_animation_requests_raise(run):
    for fps in (0.0, 0.5, 241.0, 1e6, math.nan):
        with pytest.raises(ValueError, match="fps must be between 1 and 240 frames/s"):
            an.animate(run, fps=fps)
    bad = Result(run.config, run.t, {**run.series, "state": run.series["state"][:, :0]}, run.names, {})
    with pytest.raises(ValueError, match="state series of shape"):
        an.animate(bad)
    nan = run.series["state"].copy()
    nan[6, -1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        an.animate(Result(run.config, run.t, {**run.series, "state": nan}, run.names, {}))
    with pytest.raises(ValueError, match="BikeGeometry.wheel_radius must be a finite number > 0 m"):
        an.BikeGeometry(wheel_radius=-0.3)


def test_cli_animates_a_saved_run(run, tmp_path, capsys):
    run.save(tmp_path / "saved")
    assert main(["animate", "--result", str(tmp_path / "saved"), "--out", str(tmp_path / "a.html")]) == 0
    assert (tmp_path / "a.html").stat().st_size > 100_000
    assert "wrote" in capsys.readouterr().out
    assert main(["animate", "--result", str(tmp_path / "missing"), "--out", str(tmp_path / "b.html")]) == 2


# -- headless Chromium -------------------------------------------------------
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
# Injected before the viewer's scripts: reports console.error calls, uncaught
# errors and rejected promises, and whether a WebGL canvas exists.
PROBE = """<script>
(function () {
  var say = function (kind, text) { console.log("BIKEBOT_" + kind + " " + text); };
  var error = console.error;
  console.error = function () {
    say("ERROR", Array.prototype.map.call(arguments, String).join(" "));
    error.apply(console, arguments);
  };
  window.addEventListener("error", function (e) { say("ERROR", "uncaught: " + e.message); });
  window.addEventListener("unhandledrejection", function (e) { say("ERROR", "rejection: " + e.reason); });
  window.addEventListener("load", function () {
    setTimeout(function () {
      var c = document.querySelector("canvas");
      var gl = c && (c.getContext("webgl2") || c.getContext("webgl"));
      say("READY", "canvas=" + !!c + " webgl=" + !!gl);
    }, 500);
  });
})();
</script>"""


def _screenshot(html_path: Path, png: Path, size=(800, 600), attempts=3, timeout=45.0) -> str:
    """Load the page offline in headless Chromium; return its log.

    Headless Chromium now and then never ends its virtual-time budget on the
    Meshcat page and hangs after the page has loaded, with no screenshot
    written: 1 of 100 direct runs here (the other 99 took 2-7 s), and 2 of
    about 40 test runs, one of them in CI. Such a hang is the browser's, not
    the page's (the same page renders on the next try), so a hung browser is
    killed with its whole process group and started again with a fresh
    profile, up to ``attempts`` times; a run that ends, well or badly, is
    never retried.
    """
    for attempt in range(attempts):
        try:
            return _screenshot_once(html_path, png, size, timeout)
        except subprocess.TimeoutExpired:
            if attempt == attempts - 1:
                raise
    raise AssertionError("unreachable")


def _screenshot_once(html_path: Path, png: Path, size, timeout: float) -> str:
    with tempfile.TemporaryDirectory() as profile:
        cmd = [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={profile}",
            "--host-resolver-rules=MAP * ~NOTFOUND",  # no name resolves: offline
            "--use-gl=swiftshader",
            "--enable-unsafe-swiftshader",
            "--enable-logging=stderr",
            "--v=0",
            f"--screenshot={png}",
            f"--window-size={size[0]},{size[1]}",
            "--virtual-time-budget=4000",
            html_path.as_uri(),
        ]
        process = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
        )
        try:
            _, stderr = process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)  # the browser and its renderer and GPU processes
            process.communicate()
            raise
    assert process.returncode == 0, stderr[-2000:]
    return stderr


def _load(html: str, tmp_path: Path, size=(800, 600)):
    """(console lines, errors, screenshot RGB) of ``html`` with PROBE injected."""
    head = html.index("<head>") + len("<head>")
    probed = tmp_path / "probed.html"
    probed.write_text(html[:head] + PROBE + html[head:])
    log = _screenshot(probed, tmp_path / "shot.png", size)
    console = [line for line in log.splitlines() if "CONSOLE" in line]
    errors = [line for line in console if "BIKEBOT_ERROR" in line or "Uncaught" in line]
    errors += [line for line in log.splitlines() if "net::ERR_" in line]  # tried the network
    return console, errors, matplotlib.image.imread(tmp_path / "shot.png")[..., :3]


needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium not installed (apt-get install chromium, or `make setup` as root)"
)


@needs_chromium
def test_html_renders_the_bike_offline_in_headless_chromium(run, tmp_path):
    console, errors, rgb = _load(an.write_html(run, tmp_path / "run.html").read_text(), tmp_path)
    assert any("BIKEBOT_READY canvas=true webgl=true" in line for line in console), console
    assert errors == []
    # The background and grid are grey; the bike, the fork, the flywheel and
    # the paths are saturated colours.
    saturated = (rgb.max(axis=-1) - rgb.min(axis=-1)) > 0.25
    assert saturated.sum() > 300, f"only {saturated.sum()} coloured pixels: the scene did not render"
    blue = (rgb[..., 2] - rgb[..., :2].max(axis=-1)) > 0.2  # frame and C2's path
    red = (rgb[..., 0] - rgb[..., 1:].max(axis=-1)) > 0.2  # fork and flywheel
    assert blue.sum() > 50 and red.sum() > 10


@needs_chromium
def test_the_chromium_check_sees_errors_and_blank_pages(tmp_path):
    page = '<html><head></head><body><script>console.error("boom"); missing();</script></body></html>'
    console, errors, rgb = _load(page, tmp_path)
    assert any("boom" in e for e in errors) and any("missing is not defined" in e for e in errors)
    assert any("canvas=false" in line for line in console)
    assert ((rgb.max(axis=-1) - rgb.min(axis=-1)) > 0.25).sum() == 0


def _bike_pixel_height(rgb) -> int:
    """Rows from the handlebar (red) to the bottom of the tyres (near black)
    in a screenshot, below Meshcat's "Open Controls" bar."""
    rgb = rgb[30:]
    black = rgb.max(axis=-1) < 0.2
    red = (rgb[..., 0] - rgb[..., 1:].max(axis=-1)) > 0.2
    ys, xs = np.nonzero(black)
    assert ys.size > 50, "no tyres in view"
    half = (xs.max() - xs.min()) // 2
    red_ys = np.nonzero(red[:, max(0, xs.min() - half) : xs.max() + half])[0]
    return int(ys.max() - min(ys.min(), red_ys.min()) + 1)


@needs_chromium
def test_the_camera_frames_the_bike_at_the_end_of_a_long_run(run, tmp_path):
    # A 30 m straight run (the states written down, no simulation), over
    # when the screenshot is taken (4 s of the page's virtual time): the
    # camera still frames the bike. Before, it stood back by the path's
    # extent and the bike was 12 px tall here (about 30 px in 1280x800 on
    # the demo's runs); the bike's share of the view's height does not
    # depend on the window size.
    t = np.linspace(0.0, 3.0, 31)
    states = np.zeros((len(STATE_NAMES), t.size))
    states[STATE_NAMES.index("x")] = 10.0 * t
    states[STATE_NAMES.index("speed")] = 10.0
    reference = np.zeros_like(run.series["reference"][:, :1]).repeat(t.size, axis=1)
    reference[0] = states[0]
    long_run = Result(run.config, t, {**run.series, "state": states, "reference": reference}, run.names, {})
    _, errors, rgb = _load(an.write_html(long_run, tmp_path / "run.html").read_text(), tmp_path)
    assert errors == []
    assert _bike_pixel_height(rgb) > 0.15 * rgb.shape[0]


@pytest.mark.parametrize("heading", [0.0, 2.0, -1.0])
def test_camera_distance_is_set_by_the_bike_size_and_looks_along_the_path(heading):
    xy = np.array([[3.0, 3.0 + 20.0 * math.cos(heading)], [-1.0, -1.0 + 20.0 * math.sin(heading)]])
    camera, target = an.camera_view(xy, heading=0.5, geometry=G)  # the path wins over the heading
    np.testing.assert_allclose(target, [3.0, 1.0, G.head_height / 2])  # the bike's start, Meshcat's y = -Y
    distance = np.linalg.norm(camera - target)
    # the bike's height fills BIKE_VIEW_SHARE of the vertical field of view
    view_height = 2 * distance * math.tan(math.radians(an.CAMERA_FOV_DEG) / 2)
    assert G.head_height / view_height == pytest.approx(an.BIKE_VIEW_SHARE)
    # behind the bike, 35 deg off the path's direction, 20 deg up
    look = (target - camera) / distance
    along = np.array([math.cos(heading), -math.sin(heading)])
    assert math.degrees(math.acos(look[:2] @ along / np.hypot(*look[:2]))) == pytest.approx(35.0)
    assert math.degrees(math.asin(-look[2])) == pytest.approx(20.0)
    # a taller bike puts the camera farther
    tall = an.BikeGeometry(head_height=2 * G.head_height)
    assert np.linalg.norm(np.subtract(*an.camera_view(xy, 0.5, tall))) == pytest.approx(2 * distance)


def test_grid_covers_the_whole_path():
    xy = np.array([[-5.0, 25.0], [2.0, 12.0]])  # a 30 m x 10 m path
    X = an.grid_transform(xy, margin=2.0)
    half = X[0, 0] * an.GRID_SIZE_M / 2
    centre = X[:2, 3]
    np.testing.assert_allclose(centre, [10.0, -7.0])
    assert half >= 15.0 + 2.0 - 1e-9
    assert an.grid_transform(np.zeros((2, 3)))[0, 0] == 1.0  # never smaller than Meshcat's own


def test_the_scene_moves_back_with_the_bike_so_the_camera_keeps_it():
    xy = np.array([[1.0, 4.0], [2.0, -1.0]])
    np.testing.assert_allclose(an.camera_shift(xy, 1).translation(), [3.0, 3.0, 0.0])
    np.testing.assert_allclose(an.camera_shift(xy, 0).translation(), 0.0)


class _Clock:
    """A wall clock that only sleeping advances (and a jump, to be late)."""

    def __init__(self):
        self.now, self.slept = 100.0, 0.0

    def __call__(self):
        return self.now

    def sleep(self, s):
        assert s > 0
        self.now += s
        self.slept += s


@pytest.fixture(scope="module")
def meshcat():
    from pydrake.geometry import Meshcat

    return Meshcat()


@pytest.mark.parametrize("rate", [1.0, 2.0])
def test_live_playback_sends_each_frame_when_it_is_due(run, meshcat, rate):
    clock = _Clock()
    sent = an.play_live(run, meshcat, fps=10.0, rate=rate, clock=clock, sleep=clock.sleep)
    assert sent == int(run.t[-1] * 10.0 + 1e-9) + 1
    assert clock.slept == pytest.approx((sent - 1) / 10.0 / rate)  # the run's length on the wall clock
    # the bike was drawn for the browsers to see
    assert meshcat.HasPath(f"{an.ROOT}/body/fork/front_wheel")


def test_live_playback_skips_frames_it_is_late_for(run, meshcat):
    clock = _Clock()

    def slow(s):  # every wait overruns by a whole second
        clock.sleep(s + 1.0)

    sent = an.play_live(run, meshcat, fps=10.0, clock=clock, sleep=slow)
    frames = int(run.t[-1] * 10.0 + 1e-9) + 1
    assert 1 < sent < frames / 2  # late frames dropped, the last one still shown
    with pytest.raises(ValueError, match="rate must be > 0"):
        an.play_live(run, meshcat, rate=0.0)


@pytest.mark.parametrize("rate", [1.0, 4.0])
def test_live_view_holds_the_simulation_to_the_wall_clock_and_shows_its_states(meshcat, rate):
    """simulate --meshcat: the view is called with the plant's state after
    each step; it sleeps so that the run's 2 s take 2 s / rate on the wall
    clock, and sends the state it was given, one frame each 1/fps s."""
    cfg = SimulationConfig(scenario="circle", radius=4.0, duration=2.0, transient=0.0)
    clock, seen = _Clock(), []
    view = an.LiveView(meshcat, cfg, fps=10.0, rate=rate, clock=clock, sleep=clock.sleep)
    assert meshcat.HasPath(f"{an.ROOT}/reference") and meshcat.HasPath(f"{an.ROOT}/body/fork/front_wheel")

    def observe(t, x):
        seen.append((t, np.array(x)))
        view(t, x)

    result = loop.run(config=cfg, observe=observe)
    assert clock.slept == pytest.approx(cfg.duration / rate, abs=0.011)  # within one step
    assert 10.0 * cfg.duration <= view.sent <= 10.0 * cfg.duration + 1
    t_last, x_last = seen[-1]
    assert t_last == pytest.approx(result.t[-1]) and np.allclose(x_last, result.series["state"][:, -1])
    # the wheels turn by the distance travelled: the path length of the logged states
    xy = result.series["state"][:2]
    assert view.distance == pytest.approx(np.sum(np.hypot(*np.diff(xy, axis=1))), rel=1e-3)
    with pytest.raises(ValueError, match="rate must be > 0"):
        an.LiveView(meshcat, cfg, rate=-1.0)


def test_cli_simulate_meshcat_records_the_run_into_the_out_folder(tmp_path, capsys):
    argv = ["simulate", "--scenario", "line", "--duration", "1.0", "--speed", "1.5", "--transient", "0"]
    assert main([*argv, "--meshcat", "--out", str(tmp_path)]) == 0
    page = tmp_path / "meshcat.html"
    html = page.read_text()
    assert an.network_references(html) == [] and page.stat().st_size > 100_000
    out = capsys.readouterr().out
    assert "Meshcat at http://" in out and f"wrote {page}" in out
    # the recording is in the page: a run twice as long adds its frames
    assert main([*argv[:4], "2.0", *argv[5:], "--meshcat", "--out", str(tmp_path / "longer")]) == 0
    added = (tmp_path / "longer" / "meshcat.html").stat().st_size - page.stat().st_size
    assert added > 1.0 * 30 * len(an.ANIMATED) * 7 * 4  # 1 s more at 30 frames/s, 7 float32 a pose
    assert main(["simulate", "--model", "rider", "--meshcat", "--out", str(tmp_path / "r")]) == 2


# After `simulate --meshcat` in a process, Python's cyclic collector runs on
# another thread (as a Dask client's event loop did in CI: the process
# aborted in Drake's ~Meshcat, "IsThread(main_thread_id_) failed").
_COLLECT_ELSEWHERE = """
import gc, sys, threading
from bikebot_drake.cli import main
gc.disable()  # no collection on this thread but the command's own
code = main(["simulate", "--scenario", "line", "--duration", "0.5", "--speed", "1.5", "--transient", "0",
             "--meshcat", "--out", sys.argv[1]])
worker = threading.Thread(target=gc.collect)
worker.start()
worker.join()
print("collected", code)
"""


def test_simulate_meshcat_leaves_no_meshcat_for_another_thread_to_destroy(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    done = subprocess.run(
        [sys.executable, "-c", _COLLECT_ELSEWHERE, str(tmp_path)],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-1500:]  # -6 (SIGABRT) before the fix
    assert done.stdout.splitlines()[-1] == "collected 0"


def test_cli_simulates_with_simulate_options_then_animates(tmp_path):
    out = tmp_path / "clip.html"
    argv = ["animate", "--scenario", "line", "--duration", "1.5", "--speed", "1.5", "--transient", "0"]
    assert main([*argv, "--fps", "10", "--out", str(out)]) == 0
    saved = Result.load(tmp_path / "clip_data")
    assert (saved.config.scenario, saved.config.duration, saved.config.speed) == ("line", 1.5, 1.5)
    assert out.stat().st_size > 100_000
    for fps in ("0", "1e6", "nan"):  # rejected before the simulation
        assert main(["animate", "--scenario", "line", "--fps", fps, "--out", str(out)]) == 2
