"""One task of ``vsdrake serve``: start, the still views and the auxiliary move, the plan, the
servo phase, the end (:func:`serve_task`)."""

from __future__ import annotations

import logging
import time

import numpy as np

from vsdrake.app.lcm_session import STREAM_CODES, task_crc
from vsdrake.app.serve_driver import CameraDriver, SessionError
from vsdrake.app.station_record import servo_summary_values
from vsdrake.sim.stop_rule import RUNNING, end_message, end_reason

__all__ = ["serve_task"]

log = logging.getLogger(__name__)


def _station_config(session, stream: str):
    from vsdrake.diagrams.station import StationConfig

    c = session.settings.config.controller
    return StationConfig(stream, len(session.suite.points_O), c.period_s,
                         c.max_linear_speed_mps, c.max_angular_speed_radps,
                         session.settings.channels)


def _camera_view(session, stream: str, camera, board=None):
    """The station's view with the detector (images): what the still views are taken from."""
    from pydrake.systems.framework import DiagramBuilder

    from vsdrake.diagrams.served_loop import camera_outputs
    from vsdrake.diagrams.station import make_station

    config = _station_config(session, stream)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_station(config, hardware=True,
                                                             lcm=session.lcm))
    features, visible, _ = camera_outputs(builder, station, camera, session.suite.points_O,
                                          config.period_s, board)
    builder.ExportOutput(features, "features")
    builder.ExportOutput(visible, "visible")
    if station.HasOutputPort("color_image"):
        builder.ExportOutput(station.GetOutputPort("color_image"), "color_image")
    diagram = builder.Build()
    return CameraDriver(session, diagram, station, config.period_s, stream), diagram


def _still(driver: CameraDriver, diagram, frames: int, after: float, label: str, name: str,
           timeout_s: float):
    """The mean of ``frames`` images taken at or after ``after`` (station clock), and the
    largest disc radius seen in the last one (images; 0 for features)."""
    images = []
    start = time.monotonic()
    while len(images) < frames:
        if time.monotonic() - start > timeout_s:
            raise SessionError(f"task {name!r}: no {label} images from the camera for "
                               f"{timeout_s:g} s")
        if not driver.next_frame(after):
            continue
        driver.tick(publish=False)
        f = np.array(driver.port(diagram, "features"))
        v = np.array(driver.port(diagram, "visible"))
        if not (np.all(v > 0.5) and np.all(np.isfinite(f))):
            raise ValueError(f"task {name!r}: {label} view: point(s) "
                             f"{np.flatnonzero(v < 0.5).tolist()} not in the camera's image")
        images.append(f)
    radius = 0.0
    if diagram.HasOutputPort("color_image"):
        from vsdrake.vision.discs import detect_discs_and_radii, disc_colours

        rgba = np.array(driver.port(diagram, "color_image").data)
        radii = detect_discs_and_radii(rgba, disc_colours(len(images[0]) // 2))[3]
        radius = float(np.nanmax(radii))
    return np.mean(images, axis=0).reshape(-1, 2), radius


def _views(session, index: int, task, stream: str, t_ready: float, board=None):
    """The initial and auxiliary still views (the auxiliary move and back asked for)."""
    camera = session.suite.camera_for(task)
    frames = session.settings.config.still_frames
    driver, diagram = _camera_view(session, stream, camera, board)
    timeout = max(5.0, 3.0 * frames * driver.T)
    p_initial, r0 = _still(driver, diagram, frames, t_ready, "initial", task.name, timeout)
    offset = np.asarray(task.auxiliary_offset_C, dtype=float)
    reply = session.request("move", {"task_index": index, "dx": offset[0], "dy": offset[1],
                                     "dz": offset[2]})
    p_aux, r1 = _still(driver, diagram, frames, reply.get("t_s"), "auxiliary", task.name,
                       timeout)
    session.request("move", {"task_index": index, "dx": -offset[0], "dy": -offset[1],
                             "dz": -offset[2]})
    pixel = camera.pixel_size or 0.0
    return p_initial, p_aux, max(r0, r1) * pixel


def serve_task(session, index: int, task) -> dict:
    """Run one task with the station; its outcome (``name``, ``status``, ``message``, and
    ``fatal`` when the session cannot go on)."""
    from vsdrake.setup.served import prepare_served_task, printed_board

    s = session.settings
    try:
        reply = session.request("start", {
            "task_index": index, "task_crc": task_crc(task.name), "stream": STREAM_CODES[s.stream],
            "num_points": len(session.suite.points_O),
            "rate_hz": 1.0 / s.config.controller.period_s}, task.name)
    except SessionError as err:
        fatal = "did not answer" in str(err)
        return {"name": task.name, "status": "error", "message": str(err), "fatal": fatal}
    stream = next(k for k, v in STREAM_CODES.items() if v == reply.get("stream"))
    period = reply.get("period_s")
    T = s.config.controller.period_s
    if abs(period - T) > 1e-9 * T:
        message = (f"the station's camera runs at {1 / period:g} Hz but --rate is {1 / T:g} Hz: "
                   "give both the same --rate")
        session.end_task(index, "error", message, 0.0)
        return {"name": task.name, "status": "error", "message": message, "fatal": True}
    try:
        # the discs the station renders (a features stream has no detector here)
        board = printed_board(session.suite, task) if stream == "images" else None
        p_initial, p_aux, radius = _views(session, index, task, stream, reply.get("t_s"), board)
        served = prepare_served_task(session.suite, task, s.config, p_initial, p_aux,
                                     feature_radius=radius, board=board)
    except ValueError as err:
        status = session.end_task(index, "error", f"{type(err).__name__}: {err}", 0.0)
        return {"name": task.name, "status": status, "message": str(err)}
    return _servo(session, index, served, stream)


def _servo_loop(session, served, stream: str):
    from vsdrake.diagrams.served_loop import build_served_ibvs
    from vsdrake.diagrams.station import make_station
    from vsdrake.setup.served import served_stop_rule

    config = _station_config(session, stream)
    station = make_station(config, hardware=True, lcm=session.lcm)
    loop = build_served_ibvs(station, served.measurements, session.suite.points_O, served.plan,
                             served.decomposition, served.controller, lcm=session.lcm,
                             channels=session.settings.channels, task_index=session._task_index,
                             watchdog_frames=session.settings.watchdog_frames,
                             board=served.board)
    driver = CameraDriver(session, loop.diagram, loop.systems["station"], loop.period_s, stream)
    term = loop.systems["termination"]
    term.configure(term.GetMyMutableContextFromRoot(driver.context), served_stop_rule(served))
    return loop, driver


def _servo(session, index: int, served, stream: str) -> dict:
    name, cfg = served.name, served.controller
    loop, driver = _servo_loop(session, served, stream)
    reply = session.request("servo", {"task_index": index, **servo_summary_values(
        served.config.method, cfg.depth_mode, cfg.distance_guess_m, served.plan,
        served.decomposition.solution.n)})
    t_start = reply.get("t_s")
    reason, message = _run_servo(session, loop, driver, t_start)
    status = session.end_task(index, reason, message, driver.k * driver.T)
    return {"name": name, "status": status, "message": message}


def _run_servo(session, loop, driver: CameraDriver, t_start: float):
    """Step the controller by the camera until the task ends: ``(end reason, message)``."""
    term = loop.systems["termination"]
    timeout = session.settings.image_timeout_s
    try:
        while True:
            driver.next_frame(t_start)
            if time.monotonic() - driver.last_image_wall > timeout and driver.k > 0:
                session.send_zero(driver.last_capture)
                channel = session.stream_channel(
                    "images" if loop.systems["station"].HasOutputPort("color_image")
                    else "features")
                return "images_stopped", (f"no image on {channel} for {timeout:g} s: the "
                                          "controller commanded zero and stopped")
            if driver.k == 0 and not np.isfinite(driver.last_capture):
                continue  # nothing yet: the first period needs an image
            if session.station_stopped:
                return "stopped", "the station stopped the robot"
            driver.tick()
            record = term.record(term.GetMyContextFromRoot(driver.context))
            if record.code[0] != RUNNING:
                return (end_reason(record.code[0]),
                        end_message(term.stop_rule(term.GetMyContextFromRoot(driver.context)),
                                    record, 0))
    except KeyboardInterrupt:
        session.send_zero(driver.last_capture)
        try:
            session.end_task(session._task_index, "interrupted",
                             "the controller was interrupted (SIGINT/SIGTERM)", 0.0)
        except SessionError:
            pass
        raise
    except (ValueError, RuntimeError) as err:
        session.send_zero(driver.last_capture)
        log.warning("serve: the controller failed: %s", err)
        return "error", f"{type(err).__name__}: {err}"
