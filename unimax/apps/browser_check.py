"""Drive ``unimax play`` in a real browser: Debian's Chromium, headless, through Selenium.

What the browser test (``tests/test_play_browser.py``) and the measurement script
(``benchmarks/play_browser.py``) share: find the browser and its driver (or say why not),
open the page, wait until the viewer is connected, take a screenshot, count the character's
pixels in it, press a key, and read back when the page saw the key (``Date.now()`` in a
capturing ``keydown`` listener, comparable with the server's ``time.time()``).

Chromium renders WebGL in software here (SwiftShader): slow on a busy 2-core machine, so
every wait has a generous limit and screenshots go through the DevTools protocol
(``Page.captureScreenshot``), which does not give up after chromedriver's 10-second
renderer timeout.
"""

from __future__ import annotations

import base64
import shutil
import time
from pathlib import Path

import numpy as np

#: Chromium's binary (Debian's launcher script, or the binary behind it) and the driver.
CHROMIUM_CANDIDATES = ("/usr/lib/chromium/chromium", "chromium", "chromium-browser", "google-chrome")
DRIVER_CANDIDATES = ("chromedriver",)
WINDOW = (960, 600)
SKIN_RGB = (217, 153, 102)  # the warrior's skin material (warrior.xml); lit by viser's default lights it stays within ~45 per channel

KEY_LISTENER = """
window.__unimaxKeys = window.__unimaxKeys || [];
if (!window.__unimaxKeyListener) {
  window.__unimaxKeyListener = true;
  window.addEventListener('keydown', e => window.__unimaxKeys.push([e.key, Date.now()]), true);
}
if (!window.__unimaxFrames) {
  window.__unimaxFrames = 1;
  const tick = () => { window.__unimaxFrames += 1; requestAnimationFrame(tick); };
  requestAnimationFrame(tick);
}
return window.__unimaxKeys.length;
"""


def find_browser() -> tuple[str | None, str | None, str]:
    """(chromium, chromedriver, reason): the paths, or None and why not (what to install)."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return None, None, "selenium is not installed (pip install 'unimax[play]')"
    browser = next((p for p in (shutil.which(c) or (c if Path(c).is_file() else None) for c in CHROMIUM_CANDIDATES) if p), None)
    driver = next((p for p in (shutil.which(c) for c in DRIVER_CANDIDATES) if p), None)
    if browser is None:
        return None, driver, "no Chromium found (apt-get install chromium chromium-driver; scripts/setup.sh does it as root)"
    if driver is None:
        return browser, None, "no chromedriver found (apt-get install chromium-driver; scripts/setup.sh does it as root)"
    return browser, driver, ""


def open_browser(browser: str, driver: str, size: tuple[int, int] = WINDOW, timeout_s: float = 180.0):
    """A headless Chromium under Selenium, with a page-load limit of ``timeout_s``."""
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    opts = Options()
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--no-first-run", "--disable-extensions",
                "--disable-background-networking", "--mute-audio", f"--window-size={size[0]},{size[1]}"):
        opts.add_argument(arg)
    opts.binary_location = browser
    d = webdriver.Chrome(service=Service(driver), options=opts)
    d.set_page_load_timeout(timeout_s)
    d.set_script_timeout(timeout_s)
    config = getattr(d.command_executor, "_client_config", None)
    if config is not None:  # a screenshot of a software-rendered page can take minutes on a busy machine
        config.timeout = max(float(config.timeout or 0), timeout_s)
    return d


def wait_until(predicate, timeout_s: float, every_s: float = 0.1) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(every_s)
    return bool(predicate())


def screenshot(d, path: str | Path) -> Path:
    """The page as a PNG at ``path`` (DevTools ``Page.captureScreenshot``)."""
    png = base64.b64decode(d.execute_cdp_cmd("Page.captureScreenshot", {"format": "png"})["data"])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(png)
    return path


def dismiss_notifications(d) -> None:
    """Close viser's toasts (e.g. "Software WebGL rendering detected"), so they do not hide the scene."""
    d.execute_script(
        "document.querySelectorAll('.mantine-Notification-closeButton, button[aria-label=\"Close\"]').forEach(b => b.click());"
    )


def color_pixels(png_path: str | Path, rgb: tuple[int, int, int], tolerance: int = 40) -> int:
    """How many pixels of the PNG lie within ``tolerance`` (per channel) of ``rgb``."""
    import imageio.v3 as iio

    img = np.asarray(iio.imread(png_path))[..., :3].astype(np.int32)
    return int((np.abs(img - np.asarray(rgb, dtype=np.int32)).max(axis=-1) <= tolerance).sum())


def press_key(d, key: str) -> None:
    """A real key press (Selenium's input, through the browser's own event path) on the page."""
    from selenium.webdriver.common.action_chains import ActionChains

    ActionChains(d).send_keys(key.lower() if len(key) == 1 else key).perform()


def install_key_listener(d) -> None:
    d.execute_script(KEY_LISTENER)


def key_times(d) -> list[tuple[str, float]]:
    """(key, seconds since the epoch) of every keydown the page saw since :func:`install_key_listener`."""
    return [(k, t / 1000.0) for k, t in d.execute_script("return window.__unimaxKeys || [];")]


def _proc_tree_cpu_s(root_pid: int) -> float:
    """User + system CPU seconds of a process and all its descendants (Linux ``/proc``)."""
    tick = 100.0
    try:
        import os

        tick = float(os.sysconf("SC_CLK_TCK"))
    except (ValueError, OSError, AttributeError):
        pass
    stats: dict[int, tuple[int, float]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        stats[int(entry.name)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / tick)
    total, todo = 0.0, [root_pid]
    while todo:
        pid = todo.pop()
        if pid in stats:
            total += stats[pid][1]
        todo.extend(p for p, (ppid, _) in stats.items() if ppid == pid)
    return total


def _pause_and_reset(d, app) -> None:
    """``P`` (pause), then ``R`` (reset: the default pose, the camera aimed at it); returns once the simulation has done both."""
    session = app.session
    press_key(d, "P")
    if not wait_until(lambda: session.paused, 60.0):
        raise RuntimeError("the pause key did not pause the simulation")
    resets = len(session.events_of("reset"))
    press_key(d, "R")
    if not wait_until(lambda: len(session.events_of("reset")) > resets, 60.0):
        raise RuntimeError("the reset key did not reset the simulation")


def _key_from_reset(d, app, key: str) -> None:
    """``P`` (pause), ``R`` (reset: the default pose), the skill ``key``, ``P`` again: the skill's first
    control step starts from the default pose, as the controllability protocol's default-pose starts do,
    whenever the keys arrive (the state at a plain key press depends on how fast the machine is)."""
    session = app.session
    _pause_and_reset(d, app)
    queued = session.pending_commands()
    press_key(d, key)
    if not wait_until(lambda: session.pending_commands() > queued, 60.0):
        raise RuntimeError(f"the key {key} queued no command while paused")
    press_key(d, "P")


def play_in_browser(app, presses: list[tuple[str, int, bool]], out_dir: str | Path, browser: str, driver_path: str, between_s: float = 0.0, judge_timeout_s: float = 120.0) -> dict:
    """Open ``app``'s page in headless Chromium, screenshot it, press each ``(key, clip, from_reset)`` in turn and measure.

    ``from_reset``: pause, reset, press the key, resume (:func:`_key_from_reset`), so that the skill
    starts from the default pose; its latencies then include the pause and only ``key_to_server_s``
    is a latency.

    Returns a report: whether the page connected and drew (skin-coloured pixels in ``play.png``),
    for every press when the page saw the key and when the server received it, started the
    skill and sent its first frame (``*_s`` latencies from the keydown), the encoder's label of
    the window after the command (with a model that has an encoder), the frames per second
    served while the browser watched and painted by the page (``requestAnimationFrame``), and the
    CPU the server process and the browser used per second of it.
    A press waits for the previous skill's start (and label) and then ``between_s`` seconds.
    """
    import os

    world = app.world
    out = Path(out_dir)
    report: dict = {"presses": []}
    d = open_browser(browser, driver_path)
    try:
        d.get(app.url)
        report["connected"] = wait_until(lambda: len(app.server.get_clients()) > 0, 120.0)
        report["canvas"] = wait_until(lambda: d.execute_script("return document.querySelectorAll('canvas').length") > 0, 60.0)
        time.sleep(3.0)  # the scene's first frames (software WebGL)
        dismiss_notifications(d)
        # The screenshot shows the default pose, paused: what the policy did in the seconds before
        # (a crouch, a fall, a walk out of view) depends on the machine's speed, and must not decide
        # whether the page counts as drawing the character.
        _pause_and_reset(d, app)
        time.sleep(2.0)
        png = screenshot(d, out / "play.png")
        report["screenshot"] = str(png)
        report["skin_pixels"] = color_pixels(png, SKIN_RGB, tolerance=45)
        press_key(d, "P")
        if not wait_until(lambda: not app.session.paused, 60.0):
            raise RuntimeError("the pause key did not resume the simulation")
        install_key_listener(d)
        browser_pid = d.service.process.pid
        cpu0, bcpu0, frames0, t0 = time.process_time(), _proc_tree_cpu_s(browser_pid), app.frames_sent, time.perf_counter()
        painted0 = d.execute_script("return window.__unimaxFrames || 0;")
        for key, clip, from_reset in presses:
            n_starts = len([e for e in world.session.events_of("start") if e["clip"] == clip])
            entry: dict = {"key": key, "clip": clip, "name": world.lib.clip_names[clip], "from_reset": from_reset}
            if from_reset:
                before = len(key_times(d))
                _key_from_reset(d, app, key)
                wait_until(lambda: len(key_times(d)) >= before + 4, 30.0)
                seen = before + 2  # P, R, then the skill key
            else:
                seen = len(key_times(d))
                press_key(d, key)
            entry["started"] = wait_until(lambda: len([e for e in world.session.events_of("start") if e["clip"] == clip]) > n_starts, 60.0)
            wait_until(lambda: len(key_times(d)) > seen, 30.0)
            keys = key_times(d)
            pressed = keys[seen][1] if len(keys) > seen else None
            if entry["started"]:
                start = [e for e in world.session.events_of("start") if e["clip"] == clip][n_starts]
                command = [e for e in world.session.events_of("command") if e["clip"] == clip][n_starts]
                entry["source"] = command["source"]
                wait_until(lambda: start["step"] in app.frame_epoch_of_step, 30.0)
                frame = app.frame_epoch_of_step.get(start["step"])
                if pressed is not None:
                    entry["key_to_server_s"] = command["epoch"] - pressed
                    if not from_reset:
                        entry.update(key_to_skill_step_s=start["epoch"] - pressed, key_to_first_frame_s=(frame - pressed) if frame else None)
                if world.judge is not None:
                    mine = lambda lab: lab["command_wall"] == command["wall"]  # noqa: E731 (step numbers restart at a reset)
                    wait_until(lambda: any(mine(lab) for lab in world.labels), judge_timeout_s)
                    label = next((lab for lab in world.labels if mine(lab)), None)
                    if label is not None:
                        entry.update(encoder_label=label["label_name"], encoder_share=label["share"])
            report["presses"].append(entry)
            if between_s > 0:
                time.sleep(between_s)
        painted = d.execute_script("return window.__unimaxFrames || 0;") - painted0
        seconds = time.perf_counter() - t0
        frames = app.frames_sent - frames0
        report.update(
            watched_s=seconds, frames=frames, fps_served=frames / seconds if seconds > 0 else 0.0,
            server_cpu_s_per_s=(time.process_time() - cpu0) / seconds, browser_cpu_s_per_s=(_proc_tree_cpu_s(browser_pid) - bcpu0) / seconds,
            server_cpu_ms_per_frame=1000.0 * (time.process_time() - cpu0) / max(1, frames), cores=os.cpu_count(),
            step_ms_mean=app.stats()["step_ms_mean"], browser_fps_painted=painted / seconds if seconds > 0 else 0.0,
        )
    finally:
        d.quit()
    return report
