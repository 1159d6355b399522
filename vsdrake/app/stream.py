"""The results stream of ``vsdrake run`` (``OUT.jsonl``): fingerprints, resume, one writer,
which run wrote what.

Every result line carries what produced it:

``fingerprint``
    :func:`fingerprint` of the task's content (poses, camera, target) and of the run
    settings :func:`run_settings`;
``settings``
    :func:`run_settings` itself: ``dataclasses.asdict`` of the
    :class:`~vsdrake.setup.config.RunConfig` (so a new field of ``RunConfig``,
    ``ControllerConfig`` or ``RunOptions`` is covered without a change here) and the code
    that made it, ``vsdrake: {version, revision}`` (:mod:`vsdrake.app.provenance`). Every
    field of ``RunConfig`` changes results; where outputs go (``--save-logs``, ``--plots``,
    ``--meshcat``, ``--save-frames``) is :class:`~vsdrake.app.outputs.RunOutputs`, in neither.
    The ``--arm`` settings are there only when given, and a URDF (given with ``--arm`` or in
    the task file's ``arm`` section) with the SHA-256 of its content: a changed URDF reruns.

:func:`plan_resume` reuses only results whose fingerprint matches (so never one made by
another vsdrake version or source revision: reason ``vsdrake version differs``) and whose
requested outputs exist, and says, per task, why the others run again.

Runs
    Every run appends one header line ``{"vsdrake_run": {...}}`` (:func:`run_header`: its
    ``run_id``, start time, vsdrake version and revision, mode, task counts and
    ``fingerprint_set``) before its results; the final ``OUT.json`` carries the same header
    (plus ``finished`` and ``stream``) under ``"run"``, so it always says which run it is.
    ``OUT.json`` is removed before a run changes the stream (:meth:`ResultStream.begin`) and
    written only when the run finishes (:func:`write_final`): a stale one never survives.

One writer
    :class:`ResultStream` locks the output's *name*: an exclusive ``flock`` on the lock file
    ``OUT.jsonl.lock`` (:class:`NameLock`), which a run removes only as the last thing it does
    while still holding it; a process that locks a lock file checks that the file still has
    that name, else starts again. Deleting or replacing ``OUT.jsonl`` during a run therefore
    lets no second run in. The stream file itself is ``flock``'ed too (older vsdrake versions
    lock only that). A second writer is refused with :class:`StreamBusy`.

What may be written
    The stream is never written through a symbolic link (refused; ``--overwrite`` replaces the
    link itself by a new file) and a file at ``OUT.jsonl`` that is not a results stream of
    vsdrake (no line of it is a run header or a result) is never emptied or appended to
    without ``--overwrite`` (:class:`StreamRefused`). A write that fails (disk full) is an
    :class:`~vsdrake.app.paths.OutputWriteError` naming the file.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import fcntl
import hashlib
import json
import logging
import os
import secrets
import stat
from dataclasses import dataclass, field
from pathlib import Path

from vsdrake.app.outputs import RunOutputs, missing_outputs
from vsdrake.app.paths import write_error, write_output_json
from vsdrake.app.provenance import code_identity
from vsdrake.jsonio import RESULTS_MAX_BYTES, dumps, json_safe, loads, read_json_lines
from vsdrake.sim.result import STATUSES
from vsdrake.tasks import Task, TaskSuite

__all__ = [
    "LEGACY_OUTPUT_SETTINGS",
    "RUN_HEADER_KEY",
    "NameLock",
    "ResultStream",
    "ResumePlan",
    "RunStart",
    "StreamBusy",
    "StreamHasResults",
    "StreamRefused",
    "fingerprint",
    "fingerprint_set",
    "is_run_header",
    "lock_path",
    "plan_resume",
    "read_stream",
    "run_header",
    "run_settings",
    "stream_path",
    "task_content",
    "write_final",
]

log = logging.getLogger(__name__)

#: Settings of the streams written while ``RunConfig`` held where the frames go (they change
#: no result; now :class:`~vsdrake.app.outputs.RunOutputs`): not compared by a resume.
LEGACY_OUTPUT_SETTINGS = ("save_frames", "frame_every")
#: The key of a stream's run header line, ``{"vsdrake_run": {...}}``.
RUN_HEADER_KEY = "vsdrake_run"
#: The settings key of the code that made a result (:func:`~vsdrake.app.provenance.code_identity`).
CODE_KEY = "vsdrake"


class StreamBusy(OSError):
    """Another process holds the stream's lock (a second ``vsdrake run`` on the same OUT)."""


class StreamRefused(ValueError):
    """The file at ``OUT.jsonl`` is not a results stream vsdrake may write (a symbolic link,
    not a regular file, or a file of something else)."""


class StreamHasResults(ValueError):
    """The stream (or ``OUT``) holds results of an earlier run, and neither resume nor
    overwrite was asked."""


def stream_path(out: str | os.PathLike) -> Path:
    """The JSON Lines stream beside the final JSON: ``x.json`` -> ``x.jsonl``, else ``x.jsonl``
    appended (``x`` -> ``x.jsonl``). An ``out`` ending in ``.jsonl`` is refused (it would be
    the stream's name, and the stream would become ``x.jsonl.jsonl``).

    Parameters
    ----------
    out : str or os.PathLike
        ``--out``.

    Returns
    -------
    Path
    """
    out = Path(out)
    if out.suffix == ".jsonl":
        raise ValueError(
            f"--out {out}: names the final JSON file (e.g. {out.with_suffix('.json')}); the "
            f"stream is written beside it as {out}"
        )
    return out.with_suffix(".jsonl") if out.suffix == ".json" else Path(f"{out}.jsonl")


def lock_path(stream: str | os.PathLike) -> Path:
    """The lock file of a stream: ``OUT.jsonl.lock`` (:class:`NameLock`).

    Parameters
    ----------
    stream : str or os.PathLike
        The stream.

    Returns
    -------
    Path
    """
    return Path(f"{stream}.lock")


def is_run_header(entry) -> bool:
    """Whether a parsed stream line is a run header ``{"vsdrake_run": {...}}``.

    Parameters
    ----------
    entry : Any
        The parsed line.

    Returns
    -------
    bool
    """
    return (isinstance(entry, dict) and len(entry) == 1
            and isinstance(entry.get(RUN_HEADER_KEY), dict))


def _is_result(entry) -> bool:
    """A line vsdrake wrote as a result (a name and one of its statuses)."""
    return (isinstance(entry, dict) and isinstance(entry.get("name"), str)
            and entry.get("status") in STATUSES)


def read_stream(path: str | os.PathLike) -> dict[str, dict]:
    """Results of a JSON Lines stream by task name (the last line of a name wins).

    Missing file: ``{}``. Run headers are passed over; lines that are not UTF-8, do not parse
    (a line cut by a kill) or hold a key twice are skipped with a warning naming the file and
    the line (:func:`vsdrake.jsonio.read_json_lines`), and so are lines that are not result
    entries (no string ``name``).

    Parameters
    ----------
    path : str or os.PathLike
        The stream.

    Returns
    -------
    dict of str to dict

    Raises
    ------
    ValueError
        The file is larger than :data:`vsdrake.jsonio.RESULTS_MAX_BYTES` (the message names
        it).
    """
    found: dict[str, dict] = {}
    for k, entry in read_json_lines(path, RESULTS_MAX_BYTES):
        if is_run_header(entry):
            continue
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            log.warning("%s:%d: skipping a line that is not a result entry", path, k)
            continue
        found[entry["name"]] = entry
    return found


#: How much of an existing file at ``OUT.jsonl`` is read to tell whether it is a results stream
#: [bytes]: a stream's first or second line is a run header or a result (a few KiB).
SNIFF_BYTES = 1 << 20


def _first_other_line(path: Path) -> str | None:
    """None if ``path`` is empty or holds a run header or a result line (a stream of vsdrake)
    in its first :data:`SNIFF_BYTES`; else the start of its first non-blank line (a file of
    something else). Quiet: the lines are only tried, never reported."""
    with path.open("rb") as f:
        head = f.read(SNIFF_BYTES)
    first = None
    for raw in head.split(b"\n"):
        if not raw.strip():
            continue
        with contextlib.suppress(ValueError, UnicodeDecodeError):
            entry = loads(raw.decode("utf-8"))
            if is_run_header(entry) or _is_result(entry):
                return None
        first = first if first is not None else raw[:60].decode("utf-8", "replace")
    return first


def _plain(x):
    """JSON values of ``x`` (:func:`json_safe`); anything else (a Path, an enum) as ``str``."""
    x = json_safe(x)
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_plain(v) for v in x]
    return x if x is None or isinstance(x, bool | int | float | str) else str(x)


def run_settings(config) -> dict:
    """Every setting of ``config`` (a :class:`~vsdrake.setup.config.RunConfig`: all of them
    can change a result), as plain JSON values (``dataclasses.asdict``), and the code that
    makes the results under ``"vsdrake"`` (:func:`~vsdrake.app.provenance.code_identity`:
    ``version``, ``revision``). The ``--arm`` settings (``RunConfig.arm``) are written only
    when given, as :meth:`~vsdrake.tasks.arm_spec.ArmSpec.settings` (a URDF with the SHA-256
    of its content), so that the streams of runs without them keep their fingerprints.

    Parameters
    ----------
    config : RunConfig
        The run's settings.

    Returns
    -------
    dict
    """
    settings = _plain(dataclasses.asdict(config))
    settings.pop("arm", None)
    arm = getattr(config, "arm", None)
    if arm is not None:
        settings["arm"] = _plain(arm.settings())
    return dict(settings, **{CODE_KEY: code_identity()})


def task_content(suite: TaskSuite, task: Task) -> dict:
    """What defines a task besides its name: poses, auxiliary offset, ``X_WO``, its camera,
    the target points and the file's ``arm`` section if it has one (a URDF with the SHA-256
    of its content, :meth:`~vsdrake.tasks.arm_spec.ArmSpec.settings`); the free-form ``meta``
    of the task and of the suite is not.

    Parameters
    ----------
    suite : TaskSuite
        The task file.
    task : Task
        The task.

    Returns
    -------
    dict
    """
    from vsdrake.tasks.files import dump_target, dump_task

    entry = dump_task(task, suite.points_O)
    entry.pop("meta", None)
    content = {"camera": suite.camera_for(task).to_dict(), "target": dump_target(suite),
               "task": entry}
    if suite.arm is not None:
        content["arm"] = _plain(suite.arm.settings())
    return content


def _digest(obj) -> str:
    text = json.dumps(json_safe(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:20]


def fingerprint(suite: TaskSuite, task: Task, config, settings: dict | None = None) -> str:
    """Hash of :func:`task_content` and :func:`run_settings`: equal fingerprints, same result.

    Parameters
    ----------
    suite : TaskSuite
        The task file.
    task : Task
        The task.
    config : RunConfig
        The run's settings.
    settings : dict or None
        ``run_settings(config)`` if computed already (the fingerprints of a run's tasks).

    Returns
    -------
    str
        20 hexadecimal digits.
    """
    settings = run_settings(config) if settings is None else settings
    return _digest({"task": task_content(suite, task), "settings": settings})


def task_fingerprints(suite: TaskSuite, config) -> dict[str, str]:
    """Task name -> :func:`fingerprint` of every task of ``suite`` (the settings once)."""
    settings = run_settings(config)
    return {t.name: fingerprint(suite, t, config, settings) for t in suite.tasks}


def fingerprint_set(fingerprints: dict[str, str]) -> str:
    """One hash of a run's tasks and their fingerprints (``{name: fingerprint}``): the same
    for two runs of the same task file and settings, whatever the order of the tasks.

    Parameters
    ----------
    fingerprints : dict of str to str
        Task name -> :func:`fingerprint`.

    Returns
    -------
    str
        20 hexadecimal digits: the first 20 of the SHA-256 of the JSON object
        ``{name: fingerprint}`` with sorted keys and no spaces.
    """
    return _digest(dict(sorted(fingerprints.items())))


def _differences(old, new, prefix: str = "") -> list[str]:
    """Dotted names of the settings that differ between two :func:`run_settings` dicts."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for key in sorted(set(old) | set(new)):
            out += _differences(old.get(key), new.get(key), f"{prefix}{key}.")
        return out
    return [] if old == new else [prefix.rstrip(".")]


@dataclass
class ResumePlan:
    """What a resume reuses and what it runs again.

    Attributes
    ----------
    reused : results kept, by task name.
    rerun : task name -> why it runs (again): ``"no result"``, ``"executor error"``, ``"task
        changed"``, ``"settings differ: controller.gain"``, ``"vsdrake version differs"``,
        ``"vsdrake source revision differs"``, ``"no fingerprint (older stream)"``,
        ``"outputs not written: --plots"``.
    """

    reused: dict[str, dict] = field(default_factory=dict)
    rerun: dict[str, str] = field(default_factory=dict)

    def summary(self) -> str:
        """One line: how many results are reused and how many run again, and why."""
        why: dict[str, int] = {}
        for reason in self.rerun.values():
            why[reason] = why.get(reason, 0) + 1
        text = f"resume: reusing {len(self.reused)} result(s), running {len(self.rerun)}"
        if why:
            text += " (" + "; ".join(f"{n}: {r}" for r, n in sorted(why.items())) + ")"
        return text


def _settings_reason(old: dict, new: dict) -> str:
    """Why a result of settings ``old`` is not reused under ``new`` (same task)."""
    old = {k: v for k, v in old.items() if k not in LEGACY_OUTPUT_SETTINGS}
    code_old = old.pop(CODE_KEY, None)
    code_old = code_old if isinstance(code_old, dict) else {}
    code_new = new[CODE_KEY]
    if code_old.get("version") != code_new["version"]:
        return "vsdrake version differs"
    if code_old.get("revision") != code_new["revision"]:
        return "vsdrake source revision differs"
    diff = _differences(old, {k: v for k, v in new.items() if k != CODE_KEY})
    return "settings differ: " + ", ".join(diff) if diff else "task changed"


def plan_resume(suite: TaskSuite, config, found: dict[str, dict],
                outputs: RunOutputs | None = None,
                fingerprints: dict[str, str] | None = None) -> ResumePlan:
    """Split the tasks of ``suite`` into reused results and tasks to run, with the reason of
    each (see :class:`ResumePlan`).

    A result is reused if its fingerprint matches (same task content, same settings, same
    vsdrake version and revision), it is not an executor error, and every output that
    ``outputs`` asks for was written for it and is still there
    (:func:`~vsdrake.app.outputs.missing_outputs`); else its task runs again.

    Parameters
    ----------
    suite : TaskSuite
        The tasks.
    config : RunConfig
        The run's settings.
    found : dict of str to dict
        The stream's results (:func:`read_stream`).
    outputs : RunOutputs or None
        The outputs the run asks for.
    fingerprints : dict of str to str or None
        Task name -> :func:`fingerprint`, if known already.

    Returns
    -------
    ResumePlan
    """
    if fingerprints is None:
        fingerprints = task_fingerprints(suite, config)
    plan = ResumePlan()
    settings = run_settings(config)
    for name in found.keys() - set(suite.names):
        log.warning("resume: ignoring the result of task %r, not in the task file", name)
    for task in suite.tasks:
        entry = found.get(task.name)
        if entry is None:
            plan.rerun[task.name] = "no result"
        elif entry.get("executor_error"):
            plan.rerun[task.name] = "executor error"
        elif entry.get("fingerprint") == fingerprints[task.name]:
            missing = missing_outputs(entry, outputs, config) if outputs else []
            if missing:
                plan.rerun[task.name] = "outputs not written: " + ", ".join(missing)
            else:
                plan.reused[task.name] = entry
        elif "fingerprint" not in entry or not isinstance(entry.get("settings"), dict):
            plan.rerun[task.name] = "no fingerprint (older stream)"
        else:
            plan.rerun[task.name] = _settings_reason(entry["settings"], settings)
    return plan


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def run_header(fingerprints: dict[str, str], plan: ResumePlan, mode: str) -> dict:
    """The header of a run: what the stream's header line and ``OUT.json``'s ``"run"`` hold.

    Parameters
    ----------
    fingerprints : dict of str to str
        Task name -> :func:`fingerprint`, every task of the run.
    plan : ResumePlan
        What the run reuses and runs.
    mode : str
        ``"new"``, ``"resume"`` or ``"overwrite"``.

    Returns
    -------
    dict
        ``run_id`` (UTC start time and 8 random hex digits, e.g. ``20250102T030405Z-1a2b3c4d``),
        ``started`` (ISO 8601, UTC), ``vsdrake`` (``version``, ``revision``), ``mode``,
        ``tasks``, ``reused``, ``to_run`` and ``fingerprint_set`` (:func:`fingerprint_set`).
    """
    now = datetime.datetime.now(datetime.UTC)
    return {"run_id": f"{now:%Y%m%dT%H%M%SZ}-{secrets.token_hex(4)}",
            "started": now.isoformat(timespec="seconds"), "vsdrake": code_identity(),
            "mode": mode, "tasks": len(fingerprints), "reused": len(plan.reused),
            "to_run": len(plan.rerun), "fingerprint_set": fingerprint_set(fingerprints)}


@dataclass
class RunStart:
    """A run that has begun (:meth:`ResultStream.begin`).

    Attributes
    ----------
    plan : what it reuses and what it runs.
    fingerprints : task name -> :func:`fingerprint`.
    header : its :func:`run_header` (written to the stream).
    """

    plan: ResumePlan
    fingerprints: dict[str, str]
    header: dict


def write_final(out: str | os.PathLike, start: RunStart, results: list[dict]) -> Path:
    """Write ``OUT.json`` of a finished run: ``{"run": header, "results": [...]}``, the header
    of :func:`run_header` plus ``finished`` (ISO 8601, UTC) and ``stream`` (its file name).

    Parameters
    ----------
    out : str or os.PathLike
        ``--out``.
    start : RunStart
        The run.
    results : list of dict
        Its results, in task order.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    OutputWriteError
        It could not be written (disk full; no ``.tmp`` is left): the message names the file
        and says that the results are in the stream.
    """
    stream = stream_path(out)
    run = dict(start.header, finished=_now(), stream=stream.name)
    return write_output_json(out, {"run": run, "results": results},
                             kept=f"every result is in {stream}: rerun with --resume to write "
                             f"{Path(out).name}")


class NameLock:
    """An exclusive lock on a file *name* (not on whatever file has it at the moment).

    ``acquire`` opens (creating) the lock file, ``flock``'s it without waiting, then checks
    that the name still refers to the file it locked, and starts again if not (another
    process removed it in between). ``release`` removes the name while still holding the
    lock, then unlocks: a process that had opened the old file finds it no longer has the
    name. Removing the lock file by hand while a run holds it would let a second run in.

    Parameters
    ----------
    path : str or os.PathLike
        The lock file.
    what : str
        What is locked, for the message of :class:`StreamBusy`.
    """

    def __init__(self, path: str | os.PathLike, what: str):
        self.path, self.what, self.fd = Path(path), what, None

    def _same(self, fd: int) -> bool:
        try:
            a, b = os.fstat(fd), os.lstat(self.path)
        except OSError:
            return False
        return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)

    def acquire(self) -> None:
        """Take the lock.

        Raises
        ------
        StreamBusy
            Another process holds it.
        OSError
            The lock file cannot be made (the message names it).
        """
        for _ in range(100):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC,
                             0o666)
            except OSError as err:
                raise OSError(err.errno, f"cannot create the lock file {self.path}: "
                              f"{err.strerror}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise StreamBusy(
                    f"{self.what}: another vsdrake run is writing this stream (same --out; it "
                    f"holds {self.path}); wait for it to finish or use another --out"
                ) from None
            if self._same(fd):
                self.fd = fd
                return
            os.close(fd)  # removed (by its last holder) or replaced while we locked it
        raise StreamBusy(f"{self.what}: could not lock {self.path}")

    def release(self) -> None:
        """Remove the lock file (still holding it), then release it."""
        if self.fd is None:
            return
        try:
            if self._same(self.fd):
                with contextlib.suppress(OSError):
                    os.unlink(self.path)
        finally:
            os.close(self.fd)
            self.fd = None


class ResultStream:
    """The stream, open for appending under the lock of its name (one writer at a time).

    ``with ResultStream(path) as s:`` locks (or raises :class:`StreamBusy`) and opens the
    stream (a symbolic link is refused, or with ``replace_link`` replaced by a new file;
    anything but a regular file is refused); then :meth:`begin` starts a run (or refuses it)
    and :meth:`add` appends one flushed, fsync'ed line per result. The lock is released when
    the block ends.

    Parameters
    ----------
    path : str or os.PathLike
        The stream.
    replace_link : bool
        A symbolic link at ``path`` is removed (its target untouched) and a new stream made
        (``--overwrite``); else it is refused.
    """

    def __init__(self, path: str | os.PathLike, replace_link: bool = False):
        self.path = Path(path)
        self.replace_link = replace_link
        self.file = None
        self.lock = NameLock(lock_path(self.path), str(self.path))

    def __enter__(self) -> ResultStream:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.lock.acquire()
        try:
            self._open()
        except BaseException:
            self.lock.release()
            raise
        return self

    def _open(self) -> None:
        try:
            st = os.lstat(self.path)
        except FileNotFoundError:
            st = None
        if st is not None and stat.S_ISLNK(st.st_mode):
            if not self.replace_link:
                raise StreamRefused(
                    f"{self.path}: is a symbolic link (to {os.readlink(self.path)}); vsdrake "
                    "never writes its stream through a link: remove it, use another --out, or "
                    "--overwrite to replace the link by a new stream (its target is left as "
                    "it is)")
            os.unlink(self.path)
        elif st is not None and not stat.S_ISREG(st.st_mode):
            raise StreamRefused(f"{self.path}: is not a regular file; use another --out")
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW
                     | os.O_CLOEXEC, 0o666)  # never truncate before the lock
        self.file = os.fdopen(fd, "a", encoding="utf-8")
        try:  # older vsdrake versions lock the stream itself
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.file.close()
            raise StreamBusy(
                f"{self.path}: another vsdrake run is writing this stream (same --out); wait "
                "for it to finish or use another --out"
            ) from None

    def __exit__(self, *exc) -> None:
        try:
            if not self._still_named():
                log.warning("%s was removed or replaced during the run: this run's results "
                            "are not in it (they are in the final JSON if the run finished)",
                            self.path)
            self._close(failed=exc[1] is not None)
        finally:
            self.lock.release()

    def _close(self, failed: bool) -> None:
        """Close the stream (the file is closed even if its last flush fails: a full disk
        keeps the unwritten part of a line in the buffer); a failure is an
        :class:`~vsdrake.app.paths.OutputWriteError` unless the run already failed."""
        try:
            self.file.close()
        except OSError as err:
            if not failed:  # else the run's own error (e.g. this write's) is the one to say
                raise write_error(self.path, err, "rerun with --resume") from err

    def _still_named(self) -> bool:
        try:
            a, b = os.fstat(self.file.fileno()), os.lstat(self.path)
        except OSError:
            return False
        return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)

    def read(self) -> dict[str, dict]:
        """The results in the stream (see :func:`read_stream`)."""
        return read_stream(self.path)

    def count_lines(self) -> int:
        """Lines that parse as result entries."""
        return len(self.read())

    def begin(self, suite: TaskSuite, config, out: str | os.PathLike, *, resume: bool = False,
              overwrite: bool = False, outputs: RunOutputs | None = None) -> RunStart:
        """Start a run on this stream, or refuse it before anything changes.

        Refused: a file that is not a results stream (:class:`StreamRefused`) unless
        ``overwrite``; without ``resume``, a stream holding results, or an ``out`` file while
        the stream holds none (:class:`StreamHasResults`), unless ``overwrite``. Then, in this
        order: ``out`` is removed (a stale final file never survives a run that changes the
        stream), the stream is emptied (unless ``resume``), and the run's header line is
        appended.

        Parameters
        ----------
        suite : TaskSuite
            The tasks.
        config : RunConfig
            The run's settings.
        out : str or os.PathLike
            ``--out``, the final JSON file.
        resume : bool
            Keep the results that :func:`plan_resume` reuses.
        overwrite : bool
            Start afresh whatever the stream holds.
        outputs : RunOutputs or None
            The outputs the run asks for (a reused result must have them).

        Returns
        -------
        RunStart

        Raises
        ------
        StreamRefused, StreamHasResults
            Nothing was changed.
        OutputWriteError
            The header could not be written.
        """
        if not overwrite and self.path.stat().st_size:
            other = _first_other_line(self.path)
            if other is not None:
                raise StreamRefused(
                    f"{self.path}: is not a results stream of vsdrake run (it starts with "
                    f"{other!r}); refusing to change it: use another --out, or --overwrite to "
                    "replace it")
        found = {} if overwrite else self.read()
        prints = task_fingerprints(suite, config)
        if resume:
            plan = plan_resume(suite, config, found, outputs, prints)
            log.info("%s", plan.summary())
        elif found or (not overwrite and os.path.lexists(out)):
            held = f"{self.path} holds {len(found)} result(s)" if found else (
                f"{out} exists (and its stream {self.path.name} holds no results)")
            raise StreamHasResults(
                f"{held} of an earlier run: use --resume to keep them and run the rest, "
                "--overwrite to start afresh, or another --out")
        else:
            plan = ResumePlan(rerun=dict.fromkeys(suite.names, "no result"))
        header = run_header(prints, plan, "resume" if resume else
                            "overwrite" if overwrite else "new")
        with contextlib.suppress(FileNotFoundError):
            os.unlink(out)  # (a link: the link) before the stream changes
        try:
            if not resume:
                self.truncate()
            self.start_line()
            self._write(dumps({RUN_HEADER_KEY: header}))
        except OSError as err:
            raise write_error(self.path, err, "nothing ran") from err
        return RunStart(plan, prints, header)

    def truncate(self) -> None:
        """Empty the stream (the lock stays held)."""
        self.file.truncate(0)
        self.file.seek(0)

    def start_line(self) -> None:
        """Make sure the next line starts on a new line (a kill may have cut the last one)."""
        self.file.flush()
        if self.path.stat().st_size:
            with self.path.open("rb") as f:
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":
                    self.file.write("\n")

    def _write(self, line: str) -> None:
        self.file.write(line + "\n")
        self.file.flush()
        os.fsync(self.file.fileno())

    def add_all(self, results: list[dict]) -> list[dict]:
        """Append ``results`` (those of one job), one line each, synced to disk once.

        Parameters
        ----------
        results : list of dict
            Result entries.

        Returns
        -------
        list of dict
            Each as a resume would read it back.

        Raises
        ------
        OutputWriteError
            A line could not be written (disk full); the message names the stream.
        """
        lines = [dumps(result) for result in results]
        if not lines:
            return []
        try:
            self._write("\n".join(lines))
        except OSError as err:
            raise write_error(self.path, err, "the results written before are kept: free "
                              "space and rerun with --resume") from err
        return [json.loads(line) for line in lines]

    def add(self, result: dict) -> dict:
        """Append ``result`` as one line; returns it as a resume would read it back.

        Parameters
        ----------
        result : dict
            A result entry.

        Returns
        -------
        dict

        Raises
        ------
        OutputWriteError
            The line could not be written (disk full); the message names the stream.
        """
        line = dumps(result)
        try:
            self._write(line)
        except OSError as err:
            raise write_error(self.path, err, "the results written before are kept: free "
                              "space and rerun with --resume") from err
        return json.loads(line)

