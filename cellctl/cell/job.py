"""CellJob: one job folder, its stage graph and its manifest; runs what is stale.

Each stage runs in a child process (``python -m cellctl.cell.worker``): cancelling terminates it,
the caller's thread (a TUI) keeps the GIL, and a crash of the stage cannot corrupt the caller.
A stage writes into ``JOB/.staging/<stage>/``; only a stage that succeeds is renamed into
``JOB/<stage>/`` and recorded in the manifest (written atomically), so a cancelled, failed or
killed stage leaves the job exactly as it was before the stage started.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from cellctl import errors as E
from cellctl.cell import jobfile as J
from cellctl.cell import manifest as M
from cellctl.cell import params as P
from cellctl.cell.graph import GRAPH
from cellctl.cell.types import STAGES, FrameInfo, ParamSpec, ProgressEvent, RunCancelled, StageState
from cellctl.errors import CellError, ConfigError

STAGING, LOCK, LOGS = ".staging", ".lock", "logs"
Progress = Callable[[ProgressEvent], None]


def _stage_name(stage: str) -> str:
    if stage not in STAGES:
        raise ConfigError(f"no stage {stage!r} (stages: {', '.join(STAGES)})")
    return stage


def error_from(stage: str, kind: str, message: str) -> CellError:
    """The CellError of the class named ``kind`` (cellctl.errors), message ``"stage: message"``."""
    cls = getattr(E, kind, None)
    if not (isinstance(cls, type) and issubclass(cls, CellError)):
        cls = CellError
    err = cls(f"{stage}: {message}")
    err.stage = stage  # type: ignore[attr-defined]
    return err


class CellJob:
    """A job folder. Cheap to open; every query re-reads job.toml and the manifest."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        J.read_job_toml(self.root)  # one-line CellError when this is not a job folder
        self._running: str | None = None

    # ------------------------------------------------------------------ parameters
    def doc(self) -> dict[str, Any]:
        return J.read_job_toml(self.root)

    def param_specs(self, stage: str) -> list[ParamSpec]:
        return list(P.all_specs()[_stage_name(stage)])

    def params(self, stage: str) -> dict[str, Any]:
        doc = self.doc()
        stored = doc.get("stages", {}).get(_stage_name(stage), {})
        out = {}
        for sp in P.all_specs()[stage]:
            raw = doc.get("material", {}).get(sp.name, sp.default) if sp.name in P.MATERIAL else stored.get(sp.name, sp.default)
            out[sp.name] = P.parse(stage, sp.name, raw)
        return out

    def set_param(self, stage: str, name: str, raw: str) -> Any:
        value = P.parse(stage, name, raw)  # ParamError for an unknown stage or name too
        with self._locked_toml():
            doc = self.doc()
            if name in P.MATERIAL:
                doc.setdefault("material", {})[name] = value
            else:
                doc.setdefault("stages", {}).setdefault(stage, {})[name] = value
            J.write_job_toml(self.root, doc)
        return value

    @contextlib.contextmanager
    def _locked_toml(self) -> Iterator[None]:
        with open(self.root / ".toml.lock", "w") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            yield

    # ------------------------------------------------------------------ frames
    def _index(self) -> dict[str, Any]:
        try:
            return json.loads((self.root / J.FRAMES_JSON).read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise CellError(f"{self.root / J.FRAMES_JSON}: unreadable frame index ({err})") from err

    def excluded(self) -> list[str]:
        return list(self.doc().get("frames", {}).get("excluded", []))

    def frames(self) -> list[FrameInfo]:
        idx = self._index()["views"]
        excl = set(self.excluded())
        per: dict[str, dict[str, Any]] = {}
        det = self.root / GRAPH["reconstruct"].outputs["detections"]
        rep = self.root / GRAPH["reconstruct"].outputs["report"]
        with contextlib.suppress(OSError, ValueError, KeyError):
            for f in json.loads(det.read_text())["frames"]:
                per.setdefault(f["frame"], {}).update(targets=len(f["markers"]), dots=len(f["dots"]))
        with contextlib.suppress(OSError, ValueError, KeyError):
            for v in json.loads(rep.read_text())["per_view"]:
                per.setdefault(v["frame"], {})["view_error_px"] = v["rms_px"]
        return [FrameInfo(name, self.root / J.FRAMES / name, e["sha256"], name in excl, **per.get(name, {}))
                for name, e in idx.items()]

    def exclude_frame(self, name: str, excluded: bool = True) -> None:
        if name not in self._index()["views"]:
            raise ConfigError(f"{self.root}: no frame {name!r} in the job")
        with self._locked_toml():
            doc = self.doc()
            cur = [n for n in doc.setdefault("frames", {}).get("excluded", []) if n != name]
            doc["frames"]["excluded"] = sorted(cur + [name]) if excluded else cur
            J.write_job_toml(self.root, doc)

    def add_frames(self, source: str, count: int, interval_s: float = 0.0, *, progress: Progress | None = None,
                   cancel: threading.Event | None = None) -> list[str]:
        """Grab ``count`` more frames from a live camera (an index, a device path or a URL; a video
        file plays as one) every ``interval_s`` s into frames/ as ``grab_NNN.png``, numbered on after
        the job's grabs, and re-index frames.json (sha256, size, EXIF) as the import does: the
        import stage and everything after it go stale. Returns the new frame names. Refused while a
        stage runs. A frame that cannot be read (or a cancel) ends the grab with one line; the
        frames grabbed before it are kept and indexed."""
        from cellctl.cell.grabbing import add_frames

        with self._run_lock():
            return add_frames(self.root, str(source), int(count), float(interval_s), progress, cancel)

    # ------------------------------------------------------------------ artefacts and state
    def artefact(self, stage: str, name: str) -> Path:
        outs = GRAPH[_stage_name(stage)].outputs
        if name not in outs:
            raise ConfigError(f"{stage}: no artefact {name!r} (it has: {', '.join(outs)})")
        return self.root / outs[name]

    def manifest(self) -> dict[str, Any]:
        return M.load(self.root)

    def input_hash(self, stage: str, manifest: dict[str, Any] | None = None) -> str:
        """sha256 over the stage's parameters, its upstream outputs (as recorded) and its job inputs."""
        man = manifest if manifest is not None else self.manifest()
        g = GRAPH[stage]
        parts: dict[str, Any] = {"stage": stage, "params": self.params(stage),
                                 "reads": {rel: self._recorded(man, rel) for rel in g.reads}}
        if "frames" in g.inputs:
            parts["frames"] = [self._index(), self.excluded()]
        if "camera_cal" in g.inputs:
            cal = self.root / J.CAMERA_JSON
            parts["camera_cal"] = M.sha256_file(cal) if cal.is_file() else None
        if "machine" in g.inputs:
            parts["machine"] = M.sha256_file(self.root / J.MACHINE_TOML)
        if "outline" in g.inputs:
            line = self.root / J.OUTLINE_JSON
            parts["outline"] = M.sha256_file(line) if line.is_file() else None
        return M.sha256_json(parts)

    @staticmethod
    def _recorded(man: dict[str, Any], rel: str) -> str | None:
        """The sha256 the manifest records for artefact ``rel`` (None: not produced)."""
        rec = (man["stages"].get(rel.split("/")[0], {}).get("ok") or {}).get("outputs", {})
        return rec.get(rel, {}).get("sha256")

    def _running_stage(self, man: dict[str, Any]) -> str | None:
        if self._running:
            return self._running
        run = man.get("running")
        if not run:
            return None
        with open(self.root / LOCK, "a") as fh:      # a live run holds the lock
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return run.get("stage")
            fcntl.flock(fh, fcntl.LOCK_UN)
        return None

    def status(self) -> list[StageState]:
        man = self.manifest()
        running = self._running_stage(man)
        out: list[StageState] = []
        fresh: set[str] = set()
        for s in STAGES:
            rec = man["stages"].get(s, {})
            ok = rec.get("ok")
            h = self.input_hash(s, man)
            if s == running:
                state = "running"
            elif rec.get("error") and rec.get("error_hash") == h:
                state = "failed"
            elif ok and ok["input_hash"] == h and set(GRAPH[s].needs) <= fresh and M.outputs_intact(self.root, ok["outputs"]):
                state = "fresh"
                fresh.add(s)
            elif not ok:
                state = "never"
            else:
                state = "stale"
            out.append(StageState(s, state, dict(ok["figures"]) if ok else {}, ok["duration_s"] if ok else None,
                                  rec.get("error"), tuple(ok["outputs"]) if ok else ()))
        return out

    # ------------------------------------------------------------------ running
    def run(self, *, until: str | None = None, from_: str | None = None, force: Sequence[str] = (),
            cut: bool = False, progress: Progress | None = None, cancel: threading.Event | None = None,
            controller: Any = None) -> list[StageState]:
        from cellctl.cell.graph import downstream

        last = STAGES.index(_stage_name(until)) if until else len(STAGES) - 1
        forced = {_stage_name(s) for s in force}
        if from_:
            forced |= set(downstream(_stage_name(from_)))
        cancel = cancel or threading.Event()
        emit = progress or (lambda ev: None)
        with self._run_lock():
            for stage in STAGES[:last + 1]:
                if cancel.is_set():
                    raise RunCancelled(f"{stage}: cancelled before it started")
                st = {x.name: x for x in self.status()}[stage]
                rec = self.manifest()["stages"].get(stage, {}).get("ok") or {}
                want = stage in forced or st.state != "fresh" or (stage == "cut" and cut and rec.get("figures", {}).get("mode") != "cut")
                if not want:
                    emit(ProgressEvent(stage, 1.0, "fresh, skipped", {"skipped": True}))
                    continue
                self._run_stage(stage, emit, cancel, {"cut": cut, "recut": stage in forced}, controller)
        return self.status()

    @contextlib.contextmanager
    def _run_lock(self) -> Iterator[None]:
        fh = open(self.root / LOCK, "a+")
        try:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                run = self.manifest().get("running") or {}
                raise CellError(f"{self.root}: the job is being run (pid {run.get('pid', '?')}, stage "
                                f"{run.get('stage', '?')}); wait for it or stop it") from None
            yield
        finally:
            fh.close()

    def _set_running(self, stage: str | None) -> None:
        man = self.manifest()
        if stage is None:
            man.pop("running", None)
        else:
            man["running"] = {"stage": stage, "pid": os.getpid(), "started": J.now()}
        M.save(self.root, man)

    def _run_stage(self, stage: str, emit: Progress, cancel: threading.Event, options: dict[str, Any],
                   controller: Any) -> None:
        staging = self.root / STAGING / stage
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir(parents=True)
        h = self.input_hash(stage)
        self._set_running(stage)
        self._running = stage
        emit(ProgressEvent(stage, 0.0, "started", {}))
        t0 = time.monotonic()
        try:
            if controller is not None and stage == "cut":
                figures = self._run_inprocess(stage, staging, emit, cancel, options, controller)
            else:
                figures = self._run_child(stage, staging, emit, cancel, options)
        except BaseException as err:
            self._running = None
            shutil.rmtree(staging, ignore_errors=True)
            man = self.manifest()
            man.pop("running", None)
            if not isinstance(err, (RunCancelled, KeyboardInterrupt)):
                rec = man["stages"].setdefault(stage, {})
                rec.update(error=str(err), error_hash=h, failed_at=J.now())
            M.save(self.root, man)
            raise
        duration = time.monotonic() - t0
        final = self.root / stage
        old = self.root / STAGING / f"{stage}.old"
        shutil.rmtree(old, ignore_errors=True)
        if final.exists():
            final.rename(old)
        staging.rename(final)
        shutil.rmtree(old, ignore_errors=True)
        outs = [rel for rel in GRAPH[stage].outputs.values()]
        man = self.manifest()
        man.pop("running", None)
        man["stages"][stage] = {"ok": {"input_hash": h, "params": self.params(stage),
                                       "outputs": M.outputs_record(self.root, outs), "duration_s": round(duration, 3),
                                       "figures": figures, "finished_at": J.now()}}
        M.save(self.root, man)
        self._running = None
        emit(ProgressEvent(stage, 1.0, f"done in {duration:.1f} s", {"figures": figures}))

    def _run_child(self, stage: str, staging: Path, emit: Progress, cancel: threading.Event,
                   options: dict[str, Any]) -> dict[str, Any]:
        from cellctl.cell.process import run_stage_process

        kind, value = run_stage_process(self.root, stage, staging, options, emit, cancel, self.root / LOGS)
        if kind == "error":
            raise error_from(stage, value["type"], value["message"])
        return value

    def _run_inprocess(self, stage: str, staging: Path, emit: Progress, cancel: threading.Event,
                       options: dict[str, Any], controller: Any) -> dict[str, Any]:
        from cellctl.cell.steps import StageContext, step

        ctx = StageContext(self, stage, staging, options,
                           lambda f, m, d: emit(ProgressEvent(stage, f, m, d)), cancel, controller)
        return step(stage)(ctx)


def open_job(path: Path) -> CellJob:
    return CellJob(Path(path))
