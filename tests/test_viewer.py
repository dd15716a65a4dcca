"""The live viewer: offscreen frames without a display, the panel's actions, the command, and a
real browser (Debian's chromium through Playwright) loading the page."""

import io
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

import springmesh as sm
from springmesh import engines
from springmesh.cli import main
from springmesh.errors import ParameterError
from springmesh.io import height_colors
from springmesh.viewer.app import ViewerApp
from springmesh.viewer.config import DEFAULT_MATERIAL, ViewerConfig
from springmesh.viewer.render import FrameData, Renderer, video, write_png
from springmesh.viewer.sync import surface
from tests.helpers import PlainSimulation

SMALL = ViewerConfig(
    cells=(6, 6), size=(6.0, 6.0), cube_mass=1.0, cube_edge=2.0,
    material=DEFAULT_MATERIAL.replace(angular_drag=0.07),  # not in the panel: kept on rebuild
)  # fmt: skip


def _image(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))


def _not_blank(img: np.ndarray) -> bool:
    colours = len(np.unique(img.reshape(-1, 3), axis=0))
    return float(img.astype(float).std()) > 5 and colours > 50


def test_frames_render_to_png_and_mp4_without_a_display(tmp_path, monkeypatch):
    for var in ("DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(var, raising=False)
    top = sm.grid((8, 8), size=(1.0, 1.0))
    r = Renderer(320, 240)
    r.fit(top.positions + [[0, 0, -0.3]])
    frames = []
    for i in range(6):
        p = top.positions.copy()
        p[:, 2] = -0.05 * i * np.exp(-(p[:, 0] ** 2 + p[:, 1] ** 2) / 0.1)
        frames.append(r.render(FrameData(p, top.triangles, links=top.links, ground=-0.4)))
    assert frames[0].shape == (240, 320, 3) and frames[0].dtype == np.uint8
    assert _not_blank(frames[-1])
    assert np.abs(frames[-1].astype(int) - frames[0]).max() > 50  # the sag shows
    png = write_png(tmp_path / "f.png", frames[-1])
    np.testing.assert_array_equal(_image(png), frames[-1])
    with video(tmp_path / "v.mp4", fps=10) as w:
        for f in frames:
            w.add(f)
    import imageio.v3 as iio

    back = iio.imread(tmp_path / "v.mp4", index=None)
    assert back.shape == (6, 240, 320, 3)
    assert np.abs(back[-1].astype(float) - frames[-1]).mean() < 8  # lossy, but the same picture
    # A failed recording leaves no file behind; bad names are refused.
    with pytest.raises(RuntimeError), video(tmp_path / "broken.mp4") as w:
        w.add(frames[0])
        raise RuntimeError("killed")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png", "v.mp4"]
    with pytest.raises(ParameterError, match="video"):
        video(tmp_path / "v.avi").__enter__()
    with pytest.raises(ParameterError, match="screenshot"):
        write_png(tmp_path / "f.jpg", frames[0])


@pytest.fixture
def app(tmp_path):
    a = ViewerApp(SMALL, port=0, out_dir=tmp_path)
    yield a
    a.stop()


def test_panel_actions_refuse_bad_values_and_the_loop_goes_on(app, tmp_path):
    app.advance(20)
    sim = app.sim
    assert sim.time == pytest.approx(0.2)
    # A bad value typed into the panel: refused with a message, the old simulation runs on.
    panel = app.panel
    panel.k.value = -1.0
    app.press("rebuild")
    app.tick()
    assert "rebuild refused" in app.messages[-1] and "k=-1.0" in app.messages[-1]
    assert panel.message.content == app.messages[-1]
    assert app.sim is sim
    panel.cells.value = (4.5, 4.0)
    panel.k.value = 20.0
    app.press("rebuild")
    app.tick()
    assert "cells" in app.messages[-1] and app.sim is sim
    panel.size.value = "a b"
    panel.cells.value = (4.0, 4.0)
    app.press("rebuild")
    app.tick()
    assert "invalid size='a b'" in app.messages[-1]
    app.request("drop", lambda: app.drop_cube(-2.0, 1.0))
    app.tick()
    assert "drop refused" in app.messages[-1] and "mass" in app.messages[-1]
    app.request("boom", lambda: 1 / 0)  # anything else: reported, never fatal
    app.tick()
    assert "ZeroDivisionError" in app.messages[-1]
    t = sim.time  # tick() also steps as real time asks
    app.advance(5)
    assert sim.time == pytest.approx(t + 0.05)
    # Good values rebuild; material parameters the panel does not show are kept.
    panel.size.value = "4 4"
    panel.kind.value = "beehive"
    panel.joint.value = "spring"
    panel.gravity.value = True
    app.press("rebuild")
    app.tick()
    assert app.sim is not sim and app.sim.time < 0.1
    m = app.sim.scene.material
    assert (m.k, m.joint, m.node_gravity, m.angular_drag) == (20.0, "spring", True, 0.07)
    assert app.sim.scene.topology.kind == "beehive"
    assert app.config.material is m and app.sim.scene.topology.n_nodes < 49


def test_drop_pick_pin_drag_chart_screenshot_and_record(app, tmp_path):
    sim = app.sim
    assert len(sim.objects) == 1  # the configured cube
    assert app.drop_cube(0.5, 1.0) == 1
    poses = sim.state().object_poses
    assert len(sim.objects) == 2 and poses[1, 2] > poses[0, 2]
    assert len(app.sync.objects) == 2  # and in the browser's scene
    app.advance(60)
    t, d, f = app.chart.arrays()
    assert len(t) >= 10 and d[-1] > 0 and f.max() > 0  # the cubes landed and pressed
    # Pick the centre node with a ray from above, drag it up, let it go.
    top = sim.scene.topology
    centre = int(np.argmin(np.linalg.norm(top.positions[:, :2], axis=1)))
    p = sim.state().node_positions[centre]
    assert app.pick(p + [0.1, 0.0, 10.0], np.array([-0.01, 0.0, -1.0])) == centre
    assert app.panel.node.value == centre
    assert app.pick(p + [10.0, 0.0, 10.0], np.array([0.0, 0.0, -1.0])) is None  # off the mesh
    app.set_dragging(True)
    assert sim.state().node_pinned[centre]
    app.drag_to(p + [0.0, 0.0, 3.0])
    app.advance(1)
    np.testing.assert_allclose(sim.state().node_positions[centre], p + [0, 0, 3.0], atol=1e-5)
    app.set_dragging(False)
    assert not sim.state().node_pinned[centre]
    app.pin(float(centre), True)
    assert sim.state().node_pinned[centre]
    app.set_dragging(True)  # a pinned node stays pinned after a drag
    app.set_dragging(False)
    assert sim.state().node_pinned[centre]
    with pytest.raises(ParameterError, match="node"):
        app.pin(0.0, False)  # a perimeter node is fixed by the material
    with pytest.raises(ParameterError, match="node"):
        app.pin(float(top.n_nodes), True)
    # Screenshot (with the dropped cube) and recording, offscreen.
    shot = app.screenshot("shot.png")
    assert shot == tmp_path / "shot.png" and _not_blank(_image(shot))
    assert app.messages[-1] == f"screenshot: {shot}"
    app.panel.rec_path.value = "rec.mp4"
    app.set_recording(True)
    app.advance(20)  # 0.2 s at 25 frames/s
    app.set_recording(False)
    import imageio.v3 as iio

    assert len(iio.imread(tmp_path / "rec.mp4", index=None)) >= 5
    assert "recorded" in app.messages[-1]


def test_the_viewer_records_a_usd_run(app, tmp_path):
    # The capture's USD form: the simulation's state time-sampled, not drawn images.
    from pxr import Usd, UsdGeom

    app.panel.rec_path.value = "rec.usda"
    app.set_recording(True)
    app.advance(20)  # 0.2 s at 25 frames/s
    app.set_recording(False)
    assert "recorded" in app.messages[-1] and "rec.usda" in app.messages[-1]
    stage = Usd.Stage.Open(str(tmp_path / "rec.usda"))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Mesh"))
    samples = mesh.GetPointsAttr().GetTimeSamples()
    assert len(samples) >= 5
    assert len(mesh.GetPointsAttr().Get(samples[-1])) == app.sim.scene.topology.n_nodes
    assert stage.GetPrimAtPath("/World/Objects/object_0").IsValid()  # the configured cube


@pytest.mark.parametrize("gripper", ["robotiq-2f85", "abb-smart"])
def test_frames_draw_the_models_fingers(app, gripper):
    """Offscreen frames (screenshots, recordings, ``grasp --video``) draw the model's own
    finger meshes, decimated to a bounded number of faces, where the fingers are, instead
    of the pads' boxes."""
    import time

    from springmesh.viewer.capture import draw_frame, fitted_renderer
    from springmesh.viewer.config import Show
    from springmesh.viewer.look import FRAME_FACES, finger_triangles

    app.start_grasp(gripper, 0.08)
    visuals = app.grasp.spec.table.visuals
    if not visuals:
        pytest.skip(f"{gripper}'s package is not installed")
    tri, rgb = finger_triangles(app.grasp)
    # (the SmartGripper's meshes decimate to about a fifth: their faces barely share edges)
    model_faces = sum(len(v.faces) for v in visuals)
    assert 0 < len(tri) <= max(FRAME_FACES * len(visuals), model_faces // 4)
    assert rgb.shape == (len(tri), 3)
    # every triangle near its mesh's pose (the hand spans some 0.25 m)
    assert (
        np.linalg.norm(tri.mean(axis=(0, 1)) - app.grasp.gripper.visual_poses()[0].mean(axis=0))
        < 0.25
    )
    r = fitted_renderer(app.sim, app.grasp, 320, 240)
    t0 = time.perf_counter()
    with_fingers = draw_frame(r, app.sim, app.grasp)
    assert time.perf_counter() - t0 < 5.0  # decimated: a frame, not a minute
    without = draw_frame(r, app.sim, app.grasp, Show(objects=False))
    assert (np.abs(with_fingers.astype(int) - without).sum(axis=2) > 60).sum() > 50


def test_viewer_runs_the_grasp(app):
    app.start_grasp("abb-smart", 0.08)
    assert app.grasp is not None and len(app.sync.pads) == 3
    # the model's own finger meshes are drawn (its pads and palm boxes hidden), and follow
    # the fingers: at the opening, carried by the hand
    visuals = app.grasp.spec.table.visuals
    assert len(app.sync.fingers) == len(visuals) > 0
    assert not any(h.visible for h in app.sync.pads) and all(h.visible for h in app.sync.fingers)
    opened = app.sync.finger_poses()[0]
    assert app.sim.time == pytest.approx(0.3)  # the cloth settled before the script starts
    frames = []
    while not app.grasp.done:
        app.advance(50)
        if app.grasp.phase_name == "rotate" and len(frames) < 1:
            frames.append(app.frame(320, 240))  # the cloth held up by the pads
    app.sync.update(app.sim.state())
    closed = app.sync.finger_poses()[0]
    assert np.abs(closed - opened).max() > 0.01  # the fingers closed and the hand rose
    np.testing.assert_allclose([h.position for h in app.sync.fingers], closed, atol=1e-6)
    r = app.grasp_result
    assert r is not None and r["gripper"] == "abb-smart"
    assert r["lift_achieved"] >= 0.8 * r["lift_commanded"] and r["released"]
    assert "grasp done" in app.messages[-1]
    assert frames and _not_blank(frames[0])
    t, _, force = app.chart.arrays()
    assert force.max() > 0.5  # the chart shows the pads' grip force
    with pytest.raises(ParameterError, match="gripper"):
        app.start_grasp("franka", 0.1)
    with pytest.raises(ParameterError, match="lift"):
        app.start_grasp("abb-smart", 0.5)
    app.press("reset")  # back to the configured material
    app.tick()
    assert app.grasp is None and app.sim.scene.topology.n_nodes == 49


def test_the_grasp_demo_of_view_grasp_begins_again_after_each_end(app, monkeypatch):
    # `view --grasp`: the 5.4 s sequence ended before a browser had loaded the page.
    from springmesh.viewer import app as app_module

    monkeypatch.setattr(app_module, "REPEAT_PAUSE", 0.0)
    app.start_grasp("abb-smart", 0.05, repeat=True)
    first = app.grasp
    while not first.done:
        app.advance(50)
    app.tick()  # the end is noted
    app.tick()  # and the next begins
    assert app.grasp is not None and app.grasp is not first and not app.grasp.done
    app.press("reset")
    app.tick()
    assert app.grasp is None and app._repeat is None  # a reset ends the demo


def test_an_engine_without_capabilities_runs_but_refuses_edits_and_the_grasp(tmp_path, monkeypatch):
    import springmesh.gripper.script as script
    import springmesh.viewer.app as viewer_app

    def plain_build(*args, **kwargs):
        return PlainSimulation(engines.build(*args, **kwargs))

    monkeypatch.setattr(viewer_app, "build", plain_build)
    monkeypatch.setattr(script, "build", plain_build)
    app = ViewerApp(SMALL, port=0, out_dir=tmp_path)
    try:
        assert not isinstance(app.sim, engines.RuntimeEdits)
        assert "no run-time edits" in app.messages[-1]
        assert app.panel.drop.disabled and app.panel.pin.disabled and app.panel.drag.disabled
        for name in ("drop", "pin", "grasp"):
            app.press(name)
            app.tick()
            assert f"{name} refused" in app.messages[-1], app.messages[-1]
            assert "'plain'" in app.messages[-1]
        t = app.sim.time  # tick() steps as real time asks, too
        app.advance(10)  # it still runs and draws
        assert app.sim.time == pytest.approx(t + 0.1) and _not_blank(app.frame(320, 240))
        assert len(app.sim.objects) == 1 and app.grasp is None
    finally:
        app.stop()


def test_engine_and_options_come_from_the_config(tmp_path):
    import dataclasses

    cfg = dataclasses.replace(SMALL, options={"profile": "accurate"})
    app = ViewerApp(cfg, port=0, out_dir=tmp_path)
    try:
        assert (app.sim.engine, app.sim.options.profile) == ("physx", "accurate")
        app.press("reset")
        app.tick()
        assert app.sim.options.profile == "accurate"
    finally:
        app.stop()
    with pytest.raises(ParameterError, match="profile"):
        ViewerApp(dataclasses.replace(SMALL, options={"profile": "fast"}), port=0)


def test_the_browser_surface_has_the_files_height_gradient():
    top = sm.grid((4, 4), size=(1.0, 1.0))
    p = top.positions.copy()
    p[:, 2] = p[:, 0] * 0.5  # a 0.5 m slope: the full gradient, as io.height_colors
    rgba = np.asarray(surface(top, p).visual.vertex_colors)
    np.testing.assert_array_equal(rgba, height_colors(p[:, 2]))
    p[:, 2] = 1e-7 * p[:, 0]  # float noise on a flat sheet: one colour (not blue to red)
    assert np.ptp(height_colors(p[:, 2]), axis=0).max() == 255
    rgba = np.asarray(surface(top, p).visual.vertex_colors)
    assert np.ptp(rgba.astype(int), axis=0).max() <= 1


def test_view_command_serves_then_stops(tmp_path, capsys):
    png = tmp_path / "view.png"
    code = main(["view", "grid", "--cells", "6", "6", "--size", "6", "6", "--port", "0"]
                + ["--steps", "30", "--screenshot", str(png)])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "springmesh viewer: http://127.0.0.1:" in out and "real-time factor" in out
    assert _not_blank(_image(png))
    assert main(["view", "--k", "-1", "--port", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "k=-1.0" in err
    assert main(["view", "--engine-option", "profile=fast", "--port", "0"]) == 2
    assert "profile" in capsys.readouterr().err
    assert main(["view", "--grasp", "franka", "--port", "0"]) == 2
    assert "gripper" in capsys.readouterr().err


def _chromium() -> str | None:
    for name in ("/usr/bin/chromium", shutil.which("chromium"), shutil.which("chromium-browser")):
        if name and os.access(name, os.X_OK):
            return name
    return None


CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",  # WebGL on the CPU
]  # fmt: skip

# Playwright's locators wait on the page's actionability checks, which lag far behind on
# software WebGL. The test acts on the element itself (focus, click) rather than on screen
# coordinates, which a panel redrawing a message can move between reading and clicking (CI lost
# all three clicks of a rebuild so); the keystrokes are the real keyboard's.
_ACT = """([tag, text, action]) => {
    const el = [...document.querySelectorAll(tag)].find(e => e.textContent.trim() === text);
    if (!el) return false;
    const target = tag === 'label' ? document.getElementById(el.htmlFor) : el;
    target.scrollIntoView({block: 'center'});
    if (action === 'focus') { target.focus(); target.select(); } else { target.click(); }
    return true;
}"""


def _wait(cond, timeout: float = 20.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.05)
    return False


@pytest.mark.skipif(_chromium() is None, reason="no chromium binary (scripts/setup_browser.sh)")
def test_browser_loads_panel_changes_a_parameter_rebuilds_and_screenshots(tmp_path):
    playwright = pytest.importorskip("playwright.sync_api")
    from PIL import Image

    app = ViewerApp(SMALL, port=0, out_dir=tmp_path, lite=True)
    app.start()
    try:
        with playwright.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=_chromium(), args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1000, "height": 700})
            page.goto(app.url)
            page.wait_for_selector("canvas", timeout=30_000)  # viser's 3D view
            page.wait_for_function("document.body.innerText.includes('Rebuild')", timeout=30_000)
            # At 1280 x 800 the chart is in view without scrolling (it was below the fold).
            page.set_viewport_size({"width": 1280, "height": 800})
            page.wait_for_selector(".uplot", timeout=30_000)
            bottom = page.evaluate(
                "document.querySelector('.uplot').getBoundingClientRect().bottom"
            )
            assert 0 < bottom <= 800, bottom
            page.set_viewport_size({"width": 1000, "height": 700})

            def act(tag: str, text: str, action: str) -> None:
                assert page.evaluate(_ACT, [tag, text, action]), f"no {tag} {text!r} in the panel"

            def set_k(value: float) -> bool:
                """Type k into the panel; True once the server has it. A loaded machine can
                drop keystrokes: then type again."""
                for _ in range(3):
                    act("label", "k [N/m]", "focus")
                    page.keyboard.type(f"{value:g}")
                    page.keyboard.press("Tab")
                    if _wait(lambda: app.panel.k.value == value, timeout=10.0):
                        return True
                return False

            def rebuild(done) -> bool:
                """Press Rebuild until ``done()`` (a loaded machine can lose a click)."""
                for _ in range(3):
                    act("button", "Rebuild", "click")
                    if _wait(done, timeout=20.0):
                        return True
                return False

            def said() -> str:
                return f"the viewer said: {list(app.messages)[-4:]}"

            sim = app.sim
            assert set_k(-3.0), app.panel.k.value
            assert rebuild(lambda: any("refused" in m for m in app.messages)), said()
            page.wait_for_function("document.body.innerText.includes('rebuild refused')")
            assert app.sim is sim  # the loop lives on with the old simulation

            assert set_k(25.0), app.panel.k.value
            assert rebuild(lambda: app.sim is not sim and app.sim.scene.material.k == 25.0), said()
            assert _wait(lambda: app.sim.time > 0.2)  # running live
            page.wait_for_timeout(1000)
            shot = np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"))
            Image.fromarray(shot).save(os.environ.get("SPRINGMESH_BROWSER_PNG", tmp_path / "b.png"))
            browser.close()
    finally:
        app.stop()
    assert shot.shape == (700, 1000, 3)
    view = shot[:, :600]  # the 3D canvas, left of the panel
    assert _not_blank(view), "the WebGL canvas rendered nothing"


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_backgrounded_viewer_stops_on_a_signal_with_its_summary(tmp_path, sig):
    # A new user's first hour: a shell starts a background job with SIGINT ignored, and
    # `kill -INT` did nothing; `kill -TERM` printed no summary; the address reached a
    # redirected log only at exit.
    import signal
    import subprocess
    import sys
    import time

    log = tmp_path / "view.log"
    code = "from springmesh.cli import main; import sys; sys.exit(main(sys.argv[1:]))"
    args = [sys.executable, "-c", code, "view", "--cells", "3", "3", "--port", "0"]
    with open(log, "w") as out:
        proc = subprocess.Popen(
            args, stdout=out, stderr=subprocess.STDOUT,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
        )  # fmt: skip
        try:
            deadline = time.monotonic() + 120
            while "springmesh viewer: http://" not in log.read_text():
                assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
                time.sleep(0.2)
            proc.send_signal(getattr(signal, sig))
            assert proc.wait(timeout=30) == 0, log.read_text()
        finally:
            if proc.poll() is None:
                proc.kill()
    assert "real-time factor" in log.read_text()
