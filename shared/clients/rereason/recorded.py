"""What a recording says the reasoner was asked and answered, and the frames it used.

A recording is read twice, both times in log-time order across its files
(:func:`shared.recording.series.read_messages`):

1. :func:`read_jobs`: every ``GraspRequest``, the first ``Grasp`` answering
   each (the one an arm acts on), and every ``SimModel`` (the arm puts one
   per scene, so simulated recordings hold them). A grasp answering a request
   the recording does not hold is a job too, without options.
2. :func:`frames_for`: the frames, streamed: each job gets the frame its
   grasp names (camera, seq and stamp), or, when no grasp says, the first
   frame of its camera with ``stamp >= not_before`` (the reasoner's rule),
   with the world's state at that frame when the world is simulated. Frames
   are megabytes: none is held longer than it takes the caller to use it.

Messages are told apart by the schema their channel names, not by key, so
any ``--prefix`` reads the same. A payload that does not decode is counted
and left out.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from shared import codec
from shared.errors import SchemaError
from shared.messages import Grasp, GraspRequest, RgbdFrame, SimModel, SimState
from shared.recording import well_known as wk
from shared.recording.series import read_messages
from shared.scene_state import WorldSnapshot, state_at

STATE_RING = 64  # SimStates kept per world while streaming (the reasoner's ring)


@dataclass(kw_only=True)
class Job:
    """One request as recorded: what was asked (None when only its grasp was
    recorded) and the first grasp answering it (None when none was)."""

    request_id: str
    camera: str
    request: GraspRequest | None = None
    grasp: Grasp | None = None

    @property
    def named_frame(self) -> tuple[str, int, int] | None:
        """(camera, seq, stamp_ns) of the frame the recorded grasp was computed on."""
        g = self.grasp
        if g is None or g.frame.width == 0:  # size 0: the grasp had no frame
            return None
        return g.frame.camera, g.frame.header.seq, g.frame.header.stamp_ns


@dataclass(kw_only=True)
class Recording:
    files: list[Path]
    jobs: list[Job] = field(default_factory=list)
    models: dict[str, SimModel] = field(default_factory=dict)  # model_id -> model
    malformed: int = 0

    @property
    def name(self) -> str:
        return self.files[0].name if len(self.files) == 1 else f"{self.files[0].name} (+{len(self.files) - 1})"


def _decoded(channel, message, wanted: dict[str, type], recording: Recording):
    parsed = codec.parse_encoding(wk.zenoh_encoding_of(channel))
    cls = wanted.get(parsed[0]) if parsed is not None else None
    if cls is None:
        return None
    try:
        return codec.decode(message.data, cls)
    except SchemaError:
        recording.malformed += 1
        return None


def read_jobs(files: list[Path]) -> Recording:
    """Pass 1: the requests, their first grasps and the scene models. Raises RecordingError."""
    recording = Recording(files=list(files))
    jobs: dict[str, Job] = {}
    wanted = {cls.SCHEMA: cls for cls in (GraspRequest, Grasp, SimModel)}
    for _, channel, message in read_messages(files):
        msg = _decoded(channel, message, wanted, recording)
        if isinstance(msg, GraspRequest):
            job = jobs.setdefault(msg.request_id, Job(request_id=msg.request_id, camera=msg.camera))
            job.request = job.request or msg
        elif isinstance(msg, Grasp) and msg.request_id:  # "" = continuous mode: no request to answer
            job = jobs.setdefault(msg.request_id, Job(request_id=msg.request_id, camera=msg.frame.camera))
            job.grasp = job.grasp or msg
        elif isinstance(msg, SimModel):
            recording.models[msg.model_id] = msg
    recording.jobs = list(jobs.values())
    return recording


def frames_for(recording: Recording) -> Iterator[tuple[Job, RgbdFrame | None, WorldSnapshot | None]]:
    """Pass 2: every job with its frame and scene, in the order the frames come;
    then the jobs no frame was found for, with None."""
    named: dict[tuple[str, int, int], list[Job]] = {}
    for job in recording.jobs:
        if job.named_frame is not None:  # several requests may have been served on one frame
            named.setdefault(job.named_frame, []).append(job)
    waiting = [job for job in recording.jobs if job.named_frame is None and job.request is not None]
    expected = sum(map(len, named.values())) + len(waiting)
    states: dict[str, deque[SimState]] = {}
    wanted = {RgbdFrame.SCHEMA: RgbdFrame, SimState.SCHEMA: SimState}
    done: set[str] = set()
    for _, channel, message in read_messages(recording.files):
        if len(done) == expected:
            break
        msg = _decoded(channel, message, wanted, recording)
        if isinstance(msg, SimState):
            states.setdefault(msg.world, deque(maxlen=STATE_RING)).append(msg)
        elif isinstance(msg, RgbdFrame):
            for job in _jobs_of(msg, named, waiting, done):
                done.add(job.request_id)
                yield job, msg, _scene(msg, states, recording.models)
    for job in recording.jobs:
        if job.request_id not in done:
            yield job, None, None


def _jobs_of(frame: RgbdFrame, named: dict[tuple[str, int, int], list[Job]], waiting: list[Job], done: set[str]) -> list[Job]:
    jobs = [j for j in named.get((frame.camera, frame.header.seq, frame.header.stamp_ns), ())
            if j.request_id not in done]
    jobs += [j for j in waiting if j.request_id not in done and j.camera == frame.camera
             and frame.header.stamp_ns >= j.request.not_before_ns]
    return jobs


def _scene(frame: RgbdFrame, states: dict[str, deque[SimState]], models: dict[str, SimModel]) -> WorldSnapshot | None:
    world = frame.world or (next(iter(states)) if len(states) == 1 else "")
    state = state_at(list(states.get(world, ())), frame.header.stamp_ns)
    model = models.get(state.model_id) if state is not None else None
    return WorldSnapshot(model=model, state=state) if model is not None else None
