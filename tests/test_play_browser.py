"""``unimax play`` in a real browser: headless Chromium loads the page, the character is drawn,
a skill key reaches the simulation, and the stage-1 encoder labels the next window as that skill.

With ``models/ss12`` and the Sword&Shield data in ``../shared/data`` the page simulates that controller: a plain press
of ``0`` (Atk_2xCombo01) measures the latency, then ``P R 5 P`` (pause, reset, RunRight, resume)
starts RunRight from the default pose, where the controllability protocol finds the model
performing it, and the encoder must label that window RunRight (a plain press would test the
model from whatever state the machine's speed left it in). Without them it is the clip player
on the built-in clips, and the encoder check skips, saying why. The test skips, with the reason, where Chromium, chromedriver, Selenium or
viser is missing (``scripts/setup.sh`` installs them as root; CI runs it).

``UNIMAX_PLAY_ARTIFACTS=DIR`` keeps the screenshot (``play.png``) and the measurements
(``play_browser.json``: frames per second served, key-to-skill latency, the encoder's label).
"""

from __future__ import annotations

import json
import os
import socket
import threading
import time
from pathlib import Path

import pytest

from unimax.apps.browser_check import find_browser

from conftest import SHARED_DATA, SS12_MODEL

SWORD_SHIELD = SHARED_DATA / "ase_sword_shield"
SS12_SKILL = "RL_Avatar_Atk_2xCombo01_Motion"  # the plain key press
SS12_JUDGED_SKILL = "RL_Avatar_RunLeft_Motion"  # pressed from the default pose, labelled by the encoder (models/ss12 performs it from there: models/README.md)
BUILTIN_SKILL = "squat"

pytestmark = [pytest.mark.slow, pytest.mark.browser]

try:
    import viser  # noqa: F401

    _viser_missing = ""
except ImportError:
    _viser_missing = "viser is not installed (pip install 'unimax[play]')"
_browser, _driver, _browser_missing = find_browser()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _model_available() -> bool:
    return (SS12_MODEL / "checkpoint.pt").is_file() and SWORD_SHIELD.is_dir()


@pytest.fixture(scope="module")
def played(tmp_path_factory, request):
    """One browser session on the page: a screenshot, one skill key, the measurements (a report dict)."""
    if _viser_missing or _browser_missing:
        pytest.skip(_viser_missing or _browser_missing)
    from unimax.apps.browser_check import play_in_browser
    from unimax.apps.play import SKILL_KEYS, PlayApp, build_world

    t_start = time.monotonic()
    with_model = _model_available()
    world = build_world(*request.getfixturevalue("ss12_model")) if with_model else build_world(None, None)
    skill = SS12_SKILL if with_model else BUILTIN_SKILL
    clip = world.session.clip_index(skill)
    key = SKILL_KEYS[clip]
    app = PlayApp(world, port=_free_port(), verbose=False)
    loop = threading.Thread(target=app.run, kwargs={"seconds": 600.0}, daemon=True)
    loop.start()
    out = Path(os.environ.get("UNIMAX_PLAY_ARTIFACTS") or tmp_path_factory.mktemp("play"))
    report: dict = {"mode": "ss12 model" if with_model else "clip player (built-in clips)", "with_model": with_model, "skill": skill, "key": key}
    presses = [(key, clip, False)]
    if with_model:
        judged = world.session.clip_index(SS12_JUDGED_SKILL)
        presses.append((SKILL_KEYS[judged], judged, True))
    try:
        report.update(play_in_browser(app, presses, out, _browser, _driver))
    finally:
        report["test_seconds"] = time.monotonic() - t_start
        out.mkdir(parents=True, exist_ok=True)
        (out / "play_browser.json").write_text(json.dumps(report, indent=2, default=str))
        app.close()
        loop.join(timeout=10.0)
        world.close()
    report["press"] = report["presses"][0]
    report["judged"] = report["presses"][-1]
    return report


def test_the_page_draws_the_character_and_a_skill_key_reaches_the_simulation(played):
    assert played["connected"], "the page never connected to the viser server"
    assert played["canvas"], "no WebGL canvas on the page"
    assert played["skin_pixels"] > 300, f"the character is not drawn: {played['skin_pixels']} skin-coloured pixels in {played['screenshot']}"
    press = played["press"]
    assert press["started"], f"pressing {played['key']} never started {played['skill']}"
    assert press["source"] == f"key {played['key']}", f"the command came from {press['source']!r}, not the key"
    assert press.get("key_to_skill_step_s") is not None, "the page saw no keydown"


def test_the_encoder_labels_the_window_after_the_key_as_that_skill(played):
    if not played["with_model"]:
        pytest.skip(f"needs models/ss12 and the Sword&Shield data in {SWORD_SHIELD}: the page ran as the clip player")
    judged = played["judged"]
    assert judged["started"] and judged["source"] == f"key {judged['key']}", f"pause, reset, {judged['key']}, resume never started {judged['name']}"
    assert "encoder_label" in judged, "the window after the command was never judged"
    assert judged["encoder_label"] == judged["name"], f"the encoder labels the window after the command {judged['encoder_label']}, not {judged['name']}"
