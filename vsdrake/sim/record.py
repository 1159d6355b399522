"""The record of one closed-loop run: every logged signal at the camera rate plus its context.

:class:`SimulationRecord` declares each logged signal once, as a field that names the system
and output port it is logged from; :data:`SIGNALS` is that table, and the loop builders
(:mod:`vsdrake.diagrams.servo_loops`) add one logger per entry. :class:`RunInfo` is what the
record knows besides its signals. Records save to ``.npz`` and reload; metrics
(:mod:`vsdrake.sim.metrics`) and plots (:mod:`vsdrake.plots`) read only the record.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from vsdrake.geometry.se3 import invert_pose, pose_matrix_from_vector
from vsdrake.sim.run_options import ConvergedTolerances
from vsdrake.sim.stop_rule import END_REASONS

__all__ = ["SIGNALS", "RunInfo", "SimulationRecord", "save_record", "load_record"]


def _signal(system: str, port: str):
    """A logged signal: a record field logged from ``system``'s output ``port``."""
    return field(metadata={"system": system, "port": port})


#: Where a record's end can come from besides the stop rule: a safety stop (``vsdrake
#: station``), or the simulation failed.
_END_REASONS = (*dict.fromkeys(END_REASONS.values()), "stopped", "error")


@dataclass(frozen=True)
class RunInfo:
    """What a record knows besides its signals: the task's true geometry, what the loop
    believed, its plan, and how and why the run ended.

    Attributes
    ----------
    name : str
        Task name.
    method : str
        ``"planned"`` or ``"classical"``.
    end_reason : str
        Why the run ended: a stop-rule end (``time_limit``, ``settled``, ``plateau``,
        ``behind_camera``, ``left_image``; :data:`vsdrake.sim.stop_rule.END_REASONS`),
        ``stopped`` (a safety stop of ``vsdrake station``: the controller fell silent, or a
        stop was requested) or ``error`` (the simulation failed, or a logged signal is not
        finite). A result's
        ``status`` follows from it (:func:`vsdrake.sim.result.status_of`).
    message : str
        The end in words (``""`` at the time limit).
    K_true : numpy.ndarray
        (3, 3) the camera's true intrinsics.
    K : numpy.ndarray
        (3, 3) the intrinsics the planner and controller believe.
    image_bounds : numpy.ndarray
        (2, 2) ``[[u_min, u_max], [v_min, v_max]]`` in K's image units, in the coordinates of
        the logged features (with a lens: the planner's undistorted rectangle).
    points_O : numpy.ndarray
        (N, 3) target points in the object frame O [m].
    X_WO : numpy.ndarray
        (4, 4) target pose in the world.
    X_OC_desired : numpy.ndarray
        (4, 4) true desired camera pose in the object frame.
    X_WC_initial : numpy.ndarray
        (4, 4) true initial camera pose in the world.
    p_desired : numpy.ndarray
        (N, 2) the desired image the controller regulates to (K's image units).
    period_s : float
        Camera and control period [s].
    depth_mode : str
        The controller's depth law.
    distance_guess_m : float
        The controller's prior guess of the initial distance to the target plane [m].
    plan_variant : str or None
        The plan's path family (None without a plan).
    plan_reason : str or None
        Why the planner chose it (None without a plan).
    plan_duration_s : float
        The plan's duration [s] (0 without a plan).
    plan_warnings : tuple of str
        The planner's warnings.
    n_i : numpy.ndarray
        (3,) the target plane's unit normal in the initial camera frame (the decomposition's).
    plan_path_O : numpy.ndarray or None
        (S, 3) the plan's reference camera positions in O at the true scale (plots and the
        replay only; None without a plan).
    converged_tolerances : ConvergedTolerances
        The run's tolerances of status ``converged``.
    noise_std : float
        Image noise std of every camera frame (K's image units).
    still_noise_std : float
        Image noise std of the still images the plan was made from (K's image units).
    desired_image : str
        ``"exact"`` or ``"measured"``.
    wall_time_s : float
        The task's share of the simulation's wall time [s].
    batch_size : int
        Tasks simulated in the same diagram.
    control_steps : int
        Camera frames simulated.
    """

    name: str
    method: str
    end_reason: str
    message: str
    K_true: np.ndarray
    K: np.ndarray
    image_bounds: np.ndarray
    points_O: np.ndarray
    X_WO: np.ndarray
    X_OC_desired: np.ndarray
    X_WC_initial: np.ndarray
    p_desired: np.ndarray
    period_s: float
    depth_mode: str
    distance_guess_m: float
    plan_variant: str | None
    plan_reason: str | None
    plan_duration_s: float
    plan_warnings: tuple[str, ...]
    n_i: np.ndarray
    plan_path_O: np.ndarray | None
    converged_tolerances: ConvergedTolerances
    noise_std: float
    still_noise_std: float
    desired_image: str
    wall_time_s: float
    batch_size: int
    control_steps: int

    def __post_init__(self):
        if self.end_reason not in _END_REASONS:
            raise ValueError(f"end_reason must be one of {_END_REASONS}, got "
                             f"{self.end_reason!r}")

    def to_json(self) -> dict:
        """The info as plain JSON values (arrays as nested lists)."""
        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, ConvergedTolerances):
                value = value.to_json()
            elif isinstance(value, np.ndarray):
                value = value.tolist()
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out

    @classmethod
    def from_json(cls, data: dict) -> RunInfo:
        """The info of :meth:`to_json`; also reads the ``status`` of records saved before
        ``end_reason`` (recovered from their ``message``). Unknown keys are ignored.

        Parameters
        ----------
        data : dict
            A record's info, as :meth:`to_json` wrote it.

        Returns
        -------
        RunInfo
        """
        data = dict(data)
        if "end_reason" not in data:
            data["end_reason"] = _legacy_end_reason(data.get("status", ""),
                                                    data.get("message", ""))
        kw = {}
        for f in fields(cls):
            value = data[f.name]
            if f.name == "converged_tolerances":
                value = ConvergedTolerances(**value)
            elif f.name == "plan_warnings":
                value = tuple(value)
            elif f.type.startswith("np.ndarray") and value is not None:
                value = np.asarray(value, dtype=float)
            kw[f.name] = value
        return cls(**kw)


def _legacy_end_reason(status: str, message: str) -> str:
    """The end reason of a record saved with a ``status`` (``""``, ``target_lost``,
    ``error``), from the message the stop rule wrote."""
    if status == "error":
        return "error"
    for words, reason in (("behind the camera", "behind_camera"),
                          ("left the image", "left_image"), ("image error below", "settled"),
                          ("no longer decreasing", "plateau")):
        if words in message:
            return reason
    return "time_limit"


@dataclass(frozen=True)
class SimulationRecord:
    """One closed-loop run: signals (rows = camera frames S) and context.

    Attributes
    ----------
    t : numpy.ndarray
        (S,) frame times [s].
    features : numpy.ndarray
        (S, 2N) measured image features, as the controller reads them (K's image
        coordinates; with a lens, undistorted with the believed calibration).
    depth : numpy.ndarray
        (S, N) true depths of the points in the camera frame [m] (metrics only).
    visible : numpy.ndarray
        (S, N) 1 where a point is inside the image.
    features_desired : numpy.ndarray
        (S, 2N) the reference features.
    features_desired_dot : numpy.ndarray
        (S, 2N) their rates [1/s].
    plan_phase : numpy.ndarray
        (S, 1) the plan's progress in ``[0, 1]`` (1 without a plan).
    V_WC_C : numpy.ndarray
        (S, 6) commanded camera twist ``[omega; v]`` in C [rad/s, m/s].
    time_scale : numpy.ndarray
        (S, 1) the reference's time scale.
    depth_estimate : numpy.ndarray
        (S, N) the controller's depth estimates [m].
    X_WC_vector : numpy.ndarray
        (S, 7) true camera pose ``[qw, qx, qy, qz, x, y, z]``.
    info : RunInfo
        The task geometry and run metadata.
    extra : dict
        The additional signals a camera plant or camera exports (e.g. an arm's joint
        positions ``plant_q`` and velocities ``plant_v``, a detecting camera's
        ``camera_features_exact``), each (S, n).
    """

    t: np.ndarray
    features: np.ndarray = _signal("measurement", "features")
    depth: np.ndarray = _signal("camera", "depth")
    visible: np.ndarray = _signal("camera", "visible")
    features_desired: np.ndarray = _signal("reference", "features_desired")
    features_desired_dot: np.ndarray = _signal("reference", "features_desired_dot")
    plan_phase: np.ndarray = _signal("reference", "plan_phase")
    V_WC_C: np.ndarray = _signal("controller", "V_WC_C")
    time_scale: np.ndarray = _signal("controller", "time_scale")
    depth_estimate: np.ndarray = _signal("controller", "depth_estimate")
    X_WC_vector: np.ndarray = _signal("plant", "X_WC_vector")
    info: RunInfo
    extra: dict = field(default_factory=dict)

    @property
    def X_WO(self) -> np.ndarray:
        """(4, 4) the target pose in the world (``info.X_WO``)."""
        return np.asarray(self.info.X_WO, dtype=float)

    def X_OC(self, k: int = -1) -> np.ndarray:
        """True camera pose in the object frame at frame ``k``.

        Parameters
        ----------
        k : int
            Frame index (default: the last frame).

        Returns
        -------
        numpy.ndarray
            (4, 4) ``X_OC``.
        """
        return invert_pose(self.X_WO) @ pose_matrix_from_vector(self.X_WC_vector[k])


#: The logged signals: name -> ``(system, output port)``, in record order. ``system`` is the
#: role of the loop's subsystem (``camera``, ``reference``, ``controller``, ``plant``).
SIGNALS: dict[str, tuple[str, str]] = {
    f.name: (f.metadata["system"], f.metadata["port"])
    for f in fields(SimulationRecord) if "port" in f.metadata
}


def save_record(record: SimulationRecord, path: str | Path) -> Path:
    """Write a record to ``.npz`` (signals as arrays, ``info`` as JSON).

    Parameters
    ----------
    record : SimulationRecord
        The record.
    path : str or Path
        The file (its directory is created).

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {name: getattr(record, name) for name in ("t", *SIGNALS)}
    arrays.update({f"extra__{k}": v for k, v in record.extra.items()})
    np.savez_compressed(path, info=json.dumps(record.info.to_json()), **arrays)
    return path


def load_record(path: str | Path) -> SimulationRecord:
    """Read a record written by :func:`save_record`.

    Parameters
    ----------
    path : str or Path
        The ``.npz`` file.

    Returns
    -------
    SimulationRecord
    """
    with np.load(Path(path), allow_pickle=False) as data:
        kw = {name: np.array(data[name]) for name in ("t", *SIGNALS)}
        extra = {k[len("extra__"):]: np.array(data[k]) for k in data.files
                 if k.startswith("extra__")}
        info = RunInfo.from_json(json.loads(str(data["info"])))
    return SimulationRecord(info=info, extra=extra, **kw)

