"""``unimax play``: the simulated character live in the browser, steered, and asked for skills.

The page is served by `viser <https://viser.studio>`_ (a Python library for live 3D scenes
in the browser, three.js underneath; pip-installable, with the web client prebuilt in its
wheel, so it needs no Node and no network). The Python side owns the scene: every control
step (30 per second of simulated time, at real time unless slowed down) the characters'
bodies are posed from MuJoCo's forward kinematics and the changes go out over a websocket.

On the page:

- one button, and one key, per skill (``1``–``9``, ``0``, then ``Q E T Y U I O F G H J L Z X V B N``):
  z = u_i with the progress clock at 0; the skill's name and progress are shown; at the clip's
  end control returns to the direction controller; another skill key interrupts;
- direction: ``W``/``S`` (or the arrows) faster/slower, ``A``/``D`` turn the commanded
  direction by 45°, and the same as buttons and sliders; the direction controller is the
  steering policy given with ``--steering``, else the *scripted heading fallback* (labelled);
- ``P`` pause, ``R`` reset, ``M`` slow motion (1×, 0.5×, 0.25×, 0.1×), ``C`` camera follow,
  ``K`` the kinematic reference clip beside the simulated character, ``Escape`` ends a skill.

Without a model it is a clip player: the skill keys play the clips kinematically.
"""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from unimax.apps.scene import CharacterDrawing
from unimax.apps.session import SKILL
from unimax.apps.simulation import REFERENCE_OFFSET, PlayWorld
from unimax.motion.manifest import short_clip_name as short_name  # RL_Avatar_Atk_Stab_Motion -> Atk_Stab

SKILL_KEYS = list("1234567890") + list("QETYUIOFGHJLZXVBN")
TIME_SCALES = (1.0, 0.5, 0.25, 0.1)
SPEED_STEP = 0.5  # m/s per W/S press
TURN_STEP = math.radians(45.0)
SIM_COLOR = None  # the MJCF materials
REFERENCE_COLOR = (90, 160, 255)
REFERENCE_OPACITY = 0.45
LABEL_HEIGHT = 1.95  # m above the ground


class PlayApp:
    """The viser page around a :class:`~unimax.apps.simulation.PlayWorld`, and its real-time loop."""

    def __init__(self, world: PlayWorld, host: str = "127.0.0.1", port: int = 8080, verbose: bool = True) -> None:
        import viser

        self.world = world
        self.session = world.session
        self.server = viser.ViserServer(host=host, port=port, verbose=verbose)
        self.port = self.server.get_port()
        self.host = host
        self.follow = True
        self.frames_sent = 0
        self.frame_walls: list[float] = []  # perf_counter() of every frame sent
        self.first_frame_of_step: dict[int, float] = {}  # perf_counter() when the frame a control step reached was sent
        self.frame_epoch_of_step: dict[int, float] = {}  # the same as time.time()
        self._stop = threading.Event()
        self._last_root = None
        self._ref_text = ""
        self._build_scene()
        self._build_gui()
        position, look_at = self._camera_pose()
        self.server.initial_camera.position = position  # what a new page starts from (then _aim, from where the character is)
        self.server.initial_camera.look_at = look_at
        self.server.on_client_connect(self._aim)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    # ------------------------------------------------------------------ scene
    def _build_scene(self) -> None:
        scene = self.server.scene
        scene.set_up_direction("+z")
        scene.add_grid("/ground", width=40.0, height=40.0, cell_size=0.5, section_size=2.0, plane="xy", infinite_grid=True, plane_color=(235, 235, 228), plane_opacity=1.0)
        character = self.world.character
        self.sim_drawing = CharacterDrawing(self.server, character, "simulated", SIM_COLOR) if self.world.simulated else None
        ref_color, ref_opacity = (REFERENCE_COLOR, REFERENCE_OPACITY) if self.world.simulated else (None, None)
        self.ref_drawing = CharacterDrawing(self.server, character, "reference", ref_color, ref_opacity)
        self.sim_label = scene.add_label("/labels/simulated", "simulated", position=(0.0, 0.0, LABEL_HEIGHT), anchor="bottom-center") if self.world.simulated else None
        self.ref_label = scene.add_label("/labels/reference", "reference", position=(0.0, 0.0, LABEL_HEIGHT), anchor="bottom-center")
        self.arrow = scene.add_frame("/direction", show_axes=False)
        import trimesh

        shaft = trimesh.creation.box(extents=(0.6, 0.05, 0.01))
        shaft.apply_translation((0.5, 0.0, 0.005))
        head = trimesh.creation.cone(radius=0.1, height=0.2, sections=3)
        head.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, (0, 1, 0)))
        head.apply_translation((0.8, 0.0, 0.01))
        arrow = trimesh.util.concatenate([shaft, head])
        scene.add_mesh_simple("/direction/arrow", np.asarray(arrow.vertices, np.float32), np.asarray(arrow.faces, np.uint32), color=(230, 120, 30), cast_shadow=False)

    # ------------------------------------------------------------------ GUI
    def _build_gui(self) -> None:
        gui, world, session = self.server.gui, self.world, self.session
        gui.configure_theme(control_width="medium", show_share_button=False)
        self.title = gui.add_markdown(f"**unimax play** — {world.headline()}")
        self.status = gui.add_markdown("")
        self.progress = gui.add_progress_bar(0.0, color="blue")
        self.label_md = gui.add_markdown("")
        self.fps_md = gui.add_markdown("")

        with gui.add_folder("Skills"):
            names = [short_name(n) for n in world.lib.clip_names]
            for i, name in enumerate(names):
                key = SKILL_KEYS[i] if i < len(SKILL_KEYS) else None
                button = gui.add_button(f"{key} · {name}" if key else name, hint=f"perform {world.lib.clip_names[i]} (z = u_{i}, progress clock from 0)")
                button.on_click(self._skill_callback(i, "button"))
                if key:
                    cmd = gui.add_command(f"Skill: {name}", description=f"perform {world.lib.clip_names[i]}", hotkey=key)
                    cmd.on_trigger(self._skill_callback(i, f"key {key}"))
            stop = gui.add_button("Esc · end skill")
            stop.on_click(lambda _: session.cancel_skill("button"))
            gui.add_command("End skill", hotkey="escape").on_trigger(lambda _: session.cancel_skill("key escape"))

        with gui.add_folder("Direction"):
            if world.simulated and world.direction is not None:
                gui.add_markdown(f"Direction control: {world.direction.describe()}" + (
                    "  \n*(no trained steering policy given: a scripted heading fallback, not the paper's method; `--steering RUN` loads one)*"
                    if world.direction.kind.startswith("scripted") else ""))
            elif not world.simulated:
                gui.add_markdown("*Clip player (no model): no direction control.*")
            pad = gui.add_button_group("W A S D", ["◀ A", "▲ W", "▼ S", "D ▶"])
            pad.on_click(lambda e: self._pad(e.target.value))
            self.heading_slider = gui.add_slider("heading (°)", -180, 180, 15, 0)
            self.heading_slider.on_update(lambda _: session.set_direction(heading=math.radians(self.heading_slider.value)))
            self.speed_slider = gui.add_slider("speed (m/s)", 0.0, session.max_speed, 0.5, 0.0)
            self.speed_slider.on_update(lambda _: session.set_direction(speed=self.speed_slider.value))
            for key, label, move in (("W", "faster", "▲ W"), ("S", "slower", "▼ S"), ("A", "turn left", "◀ A"), ("D", "turn right", "D ▶"),
                                     ("arrowup", "faster", "▲ W"), ("arrowdown", "slower", "▼ S"), ("arrowleft", "turn left", "◀ A"), ("arrowright", "turn right", "D ▶")):
                gui.add_command(f"Direction: {label} ({key})", hotkey=key).on_trigger(lambda _, m=move: self._pad(m))

        with gui.add_folder("View"):
            self.pause_box = gui.add_checkbox("P · pause", False)
            self.pause_box.on_update(lambda _: session.set_paused(self.pause_box.value))
            gui.add_command("Pause", hotkey="P").on_trigger(lambda _: self._toggle(self.pause_box))
            self.slow = gui.add_dropdown("M · time scale", [f"{s:g}×" for s in TIME_SCALES], initial_value="1×")
            self.slow.on_update(lambda _: session.set_time_scale(float(self.slow.value[:-1])))
            gui.add_command("Slow motion", hotkey="M").on_trigger(lambda _: self._cycle_time_scale())
            self.follow_box = gui.add_checkbox("C · camera follows", True)
            self.follow_box.on_update(lambda _: setattr(self, "follow", self.follow_box.value))
            gui.add_command("Camera follow", hotkey="C").on_trigger(lambda _: self._toggle(self.follow_box))
            self.ref_box = gui.add_checkbox("K · reference clip beside", True, disabled=not world.simulated)
            self.ref_box.on_update(lambda _: setattr(world, "show_reference", self.ref_box.value))
            gui.add_command("Reference clip", hotkey="K").on_trigger(lambda _: self._toggle(self.ref_box))
            reset = gui.add_button("R · reset")
            reset.on_click(lambda _: self._request_reset())
            gui.add_command("Reset", hotkey="R").on_trigger(lambda _: self._request_reset())
        self._reset_requested = False

    def _skill_callback(self, clip: int, source: str):
        def cb(_event: Any) -> None:
            self.session.command_skill(clip, source=source)

        return cb

    def _pad(self, move: str) -> None:
        s = self.session
        if move == "▲ W":
            s.set_direction(speed=s.speed + SPEED_STEP)
        elif move == "▼ S":
            s.set_direction(speed=s.speed - SPEED_STEP)
        elif move == "◀ A":
            s.turn(TURN_STEP)
        elif move == "D ▶":
            s.turn(-TURN_STEP)

    @staticmethod
    def _toggle(box) -> None:
        box.value = not box.value  # fires on_update, as a click would

    def _cycle_time_scale(self) -> None:
        i = TIME_SCALES.index(self.session.time_scale) if self.session.time_scale in TIME_SCALES else 0
        self.slow.value = f"{TIME_SCALES[(i + 1) % len(TIME_SCALES)]:g}×"

    def _request_reset(self) -> None:
        self._reset_requested = True

    def _camera_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Camera position and look-at point: in front of the characters, both in view side by side,
        aimed a little to their left (the screen's right, under the control panel) so that they
        stand in the free part of the page."""
        pos, yaw = self.world.root()
        ahead = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        side = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        middle = np.array([pos[0], pos[1], 0.0]) + (0.5 * REFERENCE_OFFSET if self.world.simulated else 0.0) * side
        return middle + 3.4 * ahead + np.array([0.0, 0.0, 1.4]), middle + 0.7 * side + np.array([0.0, 0.0, 0.8])

    def _aim(self, client) -> None:
        """Point ``client``'s camera at the character (a new page, or after a reset, which moves the character back to the origin)."""
        position, look_at = self._camera_pose()
        client.camera.position = position
        client.camera.look_at = look_at

    # ------------------------------------------------------------------ the loop
    def draw(self) -> None:
        world = self.world
        sim_q, ref_q = world.sim_qpos(), world.reference_qpos()
        pos, yaw = world.root()
        with self.server.atomic():
            if self.sim_drawing is not None:
                self.sim_drawing.update(sim_q)
                self.sim_label.position = (float(sim_q[0]), float(sim_q[1]), LABEL_HEIGHT)
            self.ref_drawing.update(ref_q)
            self.ref_label.visible = ref_q is not None
            if ref_q is not None:
                self.ref_label.position = (float(ref_q[0]), float(ref_q[1]), LABEL_HEIGHT)
                text = f"reference: {short_name(world.lib.clip_names[world.reference.clip])}" if world.simulated else short_name(world.lib.clip_names[world.reference.clip])
                if text != self._ref_text:
                    self.ref_label.text = self._ref_text = text
            st = self.session.status()
            show_arrow = world.simulated and st["mode"] != SKILL
            self.arrow.visible = show_arrow
            if show_arrow:
                h = math.radians(st["heading_deg"])
                self.arrow.position = (float(pos[0]), float(pos[1]), 0.0)
                self.arrow.wxyz = (math.cos(h / 2), 0.0, 0.0, math.sin(h / 2))
                self.arrow.scale = max(0.3, st["speed"] / 1.5)
            if self.follow:
                self._follow(pos)
        self._last_root = pos

    def _follow(self, pos: np.ndarray) -> None:
        if self._last_root is None:
            return
        delta = np.array([pos[0] - self._last_root[0], pos[1] - self._last_root[1], 0.0])
        if float(np.abs(delta).max()) < 1e-4 or float(np.abs(delta).max()) > 5.0:  # still, or a reset (the camera stays)
            return
        for client in self.server.get_clients().values():
            try:
                client.camera.position = client.camera.position + delta
            except AssertionError:  # the client has not reported its camera yet
                pass

    def update_status(self, fps: float) -> None:
        world, st = self.world, self.session.status()
        if st["mode"] == SKILL:
            what = "Skill" if world.simulated else "Clip player, playing"
            text = f"**{what}: {short_name(st['skill'])}** — {100 * st['progress']:.0f}% ({st['skill_time']:.1f} s)"
        elif world.simulated:
            src = world.direction.kind if world.direction is not None else "none"
            text = f"**Direction** ({src}) — heading {st['heading_deg']:+.0f}°, speed {st['speed']:.1f} m/s → {short_name(world.direction_clip) if world.direction_clip else '—'}"
        else:
            text = "**Clip player**"
        if st["paused"]:
            text += " — *paused*"
        if st["time_scale"] != 1.0:
            text += f" — *{st['time_scale']:g}× slow motion*"
        self.status.content = text
        self.progress.value = 100.0 * st["progress"]
        if world.judge is not None:
            live = world.live_label
            last = world.labels[-1] if world.labels else None
            parts = []
            if live is not None:
                parts.append(f"encoder, last 2 s: **{short_name(live[0])}** ({100 * live[1]:.0f}%)")
            if last is not None:
                parts.append(f"window after the last command ({short_name(last['name'])}): {short_name(last['label_name'])} {'✓' if last['correct'] else '✗'}")
            self.label_md.content = "  \n".join(parts)
        steps = list(world.step_seconds)
        cost = 1000.0 * float(np.mean(steps)) if steps else 0.0
        self.fps_md.content = f"{fps:.1f} frames/s served · step {cost:.1f} ms · sim step {self.session.step}"

    def run(self, seconds: float | None = None, on_frame=None) -> dict[str, Any]:
        """Serve at real time (× the time scale) until :meth:`stop` or ``seconds`` of wall time; returns :meth:`stats`."""
        world, session = self.world, self.session
        start = time.perf_counter()
        next_t = start
        last_status = 0.0
        window: list[float] = []
        fps = 0.0
        self.draw()
        while not self._stop.is_set():
            now = time.perf_counter()
            if seconds is not None and now - start >= seconds:
                break
            if self._reset_requested:
                self._reset_requested = False
                world.reset()
                self._last_root = None
                for client in self.server.get_clients().values():
                    self._aim(client)
                self.draw()
            if session.paused:
                next_t = now
                time.sleep(0.01)
            elif now < next_t:
                time.sleep(min(next_t - now, 0.005))
                continue
            else:
                next_t += world.dt / session.time_scale
                if next_t < now - 0.25:  # too far behind (a slow machine): do not try to catch up
                    next_t = now
                step = session.step
                world.step()
                self.draw()
                sent = time.perf_counter()
                self.frames_sent += 1
                self.frame_walls.append(sent)
                self.first_frame_of_step[step] = sent
                self.frame_epoch_of_step[step] = time.time()
                window.append(sent)
                if on_frame is not None:
                    on_frame(self)
            now = time.perf_counter()
            window = [t for t in window if t > now - 2.0]
            if now - last_status > 0.25:
                fps = len(window) / min(2.0, max(1e-3, now - start))
                self.update_status(fps)
                last_status = now
        return self.stats(time.perf_counter() - start)

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self.stop()
        self.server.stop()

    def stats(self, wall: float | None = None) -> dict[str, Any]:
        """Frames served, the rate, each step's compute time, and for every skill start its latency and the encoder's label."""
        walls = self.frame_walls
        steps = list(self.world.step_seconds)
        starts = self.session.events_of("start")
        out = {
            "frames": self.frames_sent,
            "wall_s": wall,
            "fps": (len(walls) - 1) / (walls[-1] - walls[0]) if len(walls) > 1 else 0.0,
            "step_ms_mean": 1000.0 * float(np.mean(steps)) if steps else None,
            "step_ms_p95": 1000.0 * float(np.percentile(steps, 95)) if steps else None,
            "skill_starts": [
                {
                    "name": e["name"], "step": e["step"], "source": self._source_of(e),
                    "command_to_step_s": e.get("latency_s"),
                    "command_to_frame_s": (self.first_frame_of_step[e["step"]] - self._command_wall(e)) if e["step"] in self.first_frame_of_step else None,
                }
                for e in starts
            ],
            "labels": [{k: v for k, v in lab.items() if k != "command_wall"} for lab in self.world.labels],
            "events": [e["event"] for e in self.session.events],
        }
        return out

    def _command_wall(self, start_event: dict) -> float:
        return start_event["wall"] - (start_event.get("latency_s") or 0.0)

    def _source_of(self, start_event: dict) -> str:
        for e in self.session.events_of("command"):
            if e["step"] == start_event["step"] and e["clip"] == start_event["clip"]:
                return e.get("source", "")
        return ""


def build_world(model: str | None, motions: str | None, steering: str | None = None, encoder: str = "", threads: int = 1):
    """A :class:`PlayWorld` for ``unimax play``'s arguments (``model`` None: the clip player on ``motions`` or the built-in clips)."""
    from unimax.apps.direction import ScriptedHeading, SteeringLatent, clip_motions
    from unimax.apps.simulation import load_play_model
    from unimax.character import load_character
    from unimax.data.sources import resolve_motion_source
    from unimax.motion.motion_lib import MotionLib

    if model is None:
        if steering:
            raise ValueError("--steering needs a MODEL (the controller it steers)")
        lib = MotionLib.from_path(resolve_motion_source(motions or ""), load_character("warrior"))
        return PlayWorld(lib)
    from unimax.eval.loading import read_checkpoint

    state = read_checkpoint(model)
    spec = motions if motions is not None else state.get("config", {}).get("motions", "")
    try:
        source = resolve_motion_source(spec)
    except FileNotFoundError as e:
        raise FileNotFoundError(f"{model} was trained on the motions {spec!r}, which are not here ({e}); fetch them or pass --motions") from None
    lib = MotionLib.from_path(source, load_character(state["character"]))
    pm = load_play_model(model, lib, encoder)
    if steering:
        direction = SteeringLatent.from_file(steering)
        direction.check_controller(pm.state, model)
    else:
        direction = ScriptedHeading(pm.centers, clip_motions(lib))
    return PlayWorld(lib, pm, direction, threads=threads)


def write_stats(stats: dict, path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(stats, indent=2, default=float))
    return p
