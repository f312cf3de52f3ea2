"""``oracle-grasp rereason``: a new prompt, model, oracle or method on recorded
frames, and what changes before any robot moves.

For every request a recording holds, the method runs again, in this process
(no bus), on the frame the recorded reasoner used, with the request's own
options; each new grasp is set against the recorded one (:mod:`.compare`)
and the results are written as JSON, Markdown and a sheet of overlays
(:mod:`.report`). The method is the reasoner's own, with its own oracle
flags, reached through the one boundary :mod:`.method`.

Exit status: 0 done; 1 ``--fail-over MM``: some grasp moved more than MM mm
or was lost; 2 bad input (files, flags, a recording without requests); 3 the
oracle could not answer any request.
"""

from __future__ import annotations

import argparse
import heapq
import logging
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from shared.annotations import AnnotationError, project_annotations
from shared.cli_parser import CliParser
from shared.clients.progress import Progress
from shared.clients.report import annotate_overlay
from shared.clients.rereason import report
from shared.clients.rereason.compare import Row, compare, over, summarise
from shared.clients.rereason.method import Reasoner, method_side
from shared.clients.rereason.recorded import Job, Recording, frames_for, read_jobs
from shared.errors import ConfigError, OracleGraspError
from shared.messages import Grasp, RgbdFrame
from shared.recording.series import group_series
from shared.scene_state import WorldSnapshot

PROG = "oracle-grasp rereason"


@dataclass(frozen=True, kw_only=True)
class RereasonConfig:
    """``files``: recordings (a split one's files together); ``sheet``: requests on the
    overlay sheet, the most moved first; ``fail_over_mm``: the gate (None: none)."""

    files: tuple[Path, ...]
    out: Path
    sheet: int = 8
    fail_over_mm: float | None = None
    json: bool = False

    def __post_init__(self) -> None:
        if not self.files:
            raise ConfigError("name at least one recording (LOG.mcap)")
        if not 0 <= self.sheet <= 100:
            raise ConfigError(f"--sheet {self.sheet}: expected 0..100 requests")
        if self.fail_over_mm is not None and not self.fail_over_mm >= 0:
            raise ConfigError(f"--fail-over {self.fail_over_mm}: expected a distance ≥ 0 mm")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of the application (the oracle's and the method's are the reasoner's)."""
    p.add_argument("files", nargs="+", type=Path, metavar="LOG.mcap",
                   help="recordings; the files of a split one (NAME_000.mcap, ..., or NAME.mcap for all) make one")
    p.add_argument("--out", type=Path, help="output folder (default out/rereason-<time>)")
    p.add_argument("--sheet", type=int, default=8, metavar="N",
                   help="requests on the side-by-side sheet, the most moved first (default 8; 0: none)")
    p.add_argument("--fail-over", type=float, metavar="MM", dest="fail_over",
                   help="exit 1 when a grasp moved more than MM millimetres or a recorded grasp is now lost")
    p.add_argument("--json", action="store_true", help="print the results as one JSON object on stdout")


def config_from_args(args: argparse.Namespace, *, default_out: Path) -> RereasonConfig:
    return RereasonConfig(files=tuple(args.files), out=args.out or default_out, sheet=args.sheet,
                          fail_over_mm=args.fail_over, json=args.json)


@dataclass(kw_only=True)
class _Run:
    rows: list[Row] = field(default_factory=list)
    moved: list[tuple[float, int, Row, bytes, bytes]] = field(default_factory=list)  # a heap of the most moved
    unreachable: int = 0
    seq: int = 0


def rereason(config: RereasonConfig, reasoner: Reasoner) -> int:
    """Run, write, report; the exit status (see the module docstring). Raises OracleGraspError for bad input."""
    recordings = [read_jobs(files) for files in group_series(config.files)]
    total = sum(len(r.jobs) for r in recordings)
    if total == 0:
        raise ConfigError(f"no grasp requests in {', '.join(map(str, config.files))} (record the cell while it "
                          "picks: `oracle-grasp demo`, or `oracle-grasp record` beside a running cell)")
    progress, state, start = Progress(total=total, stream=sys.stderr), _Run(), time.monotonic()
    for recording in recordings:
        for job, frame, scene in frames_for(recording):
            row = _one(recording, job, frame, scene, reasoner, state, config.sheet)
            state.rows.append(row)
            progress.step(f"{job.request_id}: {_moved(row)}")
    failed = over(state.rows, config.fail_over_mm) if config.fail_over_mm is not None else []
    run = {"new": reasoner.label, "recorded_by": _recorded_by(recordings), "fail_over_mm": config.fail_over_mm,
           "recordings": [r.name for r in recordings], "failed": [r.request_id for r in failed],
           "malformed": sum(r.malformed for r in recordings), "wall_s": time.monotonic() - start}
    res = report.results(state.rows, summarise(state.rows), run=run)
    pairs = [(row, rec, new) for _, _, row, rec, new in sorted(state.moved, reverse=True)]
    paths = report.write(config.out, res, state.rows, pairs)
    _say(config, res, paths)
    if state.unreachable == total:
        print(f"{PROG}: the oracle could not answer any request ({reasoner.label}); see the notes in "
              f"{paths['markdown']}", file=sys.stderr)
        return 3
    return 1 if failed else 0


def _one(recording: Recording, job: Job, frame: RgbdFrame | None, scene: WorldSnapshot | None, reasoner: Reasoner,
         state: _Run, sheet: int) -> Row:
    if frame is None:
        why = ("the recording holds no frame of the request" if job.request is not None
               else "the recording holds neither the request nor the frame its grasp names")
        return compare(job, None, None, recording=recording.name, note=why)
    state.seq += 1
    new, overlay, unreachable = reasoner.grasp(
        frame, request_id=job.request_id, options=job.request.options if job.request is not None else None,
        recorded=job.grasp, model=scene.model if scene else None, state=scene.state if scene else None, seq=state.seq)
    state.unreachable += int(unreachable)
    row = compare(job, new, scene, recording=recording.name)
    if sheet and overlay is not None and job.grasp is not None:
        key = row.moved_mm if row.moved_mm is not None else (row.moved_px or 0.0) + (1e6 if row.status_change else 0)
        recorded_jpeg = reasoner.draw(frame, job.grasp)
        if recorded_jpeg is not None:
            tiles = [_with_annotations(jpeg, scene, job.grasp) for jpeg in (recorded_jpeg, overlay)]
            heapq.heappush(state.moved, (key, len(state.rows), row, *tiles))
            if len(state.moved) > sheet:
                heapq.heappop(state.moved)
    return row


def _with_annotations(jpeg: bytes, scene: WorldSnapshot | None, grasp: Grasp) -> bytes:
    """The overlay with the scene's ground-truth grasps drawn on it, as the eval's figure sheet draws them."""
    if scene is None:
        return jpeg
    try:
        return annotate_overlay(jpeg, project_annotations(scene.model, scene.state.qpos, grasp.frame))
    except AnnotationError:
        return jpeg


def _moved(row: Row) -> str:
    if row.status_change:
        return row.status_change
    if row.moved_mm is not None:
        return f"moved {row.moved_mm:.1f} mm"
    return f"moved {row.moved_px:.1f} px" if row.moved_px is not None else row.new.status


def _recorded_by(recordings: list[Recording]) -> str:
    names = sorted({f"{j.grasp.oracle}/{j.grasp.model}" for r in recordings for j in r.jobs if j.grasp is not None})
    return ", ".join(names) or "(no grasps recorded)"


def _say(config: RereasonConfig, res: dict, paths: dict[str, Path]) -> None:
    if config.json:
        import json

        print(json.dumps(res))
        return
    s = res["summary"]
    mm, px = s["moved_mm"], s["moved_px"]
    print(f"{s['requests']} requests, {s['compared']} compared; moved median {_f(mm['median'])} mm, "
          f"max {_f(mm['max'])} mm ({_f(px['max'])} px); status changes "
          f"{sum(s['status_changes'].values())}, lost {s['lost']}")
    if res["run"]["fail_over_mm"] is not None:
        failed = res["run"]["failed"]
        print(f"--fail-over {res['run']['fail_over_mm']:g} mm: " + (f"FAILED ({', '.join(failed)})" if failed else "passed"))
    print(f"results: {paths['json']}  {paths['markdown']}  sheet: {paths.get('sheet', '(none)')}")


def _f(value) -> str:
    return "–" if value is None else f"{value:.1f}"


EPILOG = """\
examples:
  oracle-grasp rereason out/demo-*/cell.mcap --oracle annotation          # the method's ceiling on the same frames
  oracle-grasp rereason cell.mcap --oracle openai --base-url http://gpu:8000/v1 --model NAME --prompts mine.json
  oracle-grasp rereason cam_000.mcap cam_001.mcap --fail-over 20           # CI gate: exit 1 when a grasp moves > 20 mm

For every recorded request the method runs on the frame the recorded grasp names, with the request's own
options and the method the recorded grasp names (--method paper|refined [--without ...] sets another); the table
sets recorded against new: refined pixel p*, angle, depth, status, the distance between the two grasps (px, and
mm between their points), queries and time. Simulated recordings hold the scene, so both are also scored against
its annotations. Writes OUT/rereason.json, OUT/rereason.md and OUT/sheet.png (recorded | new overlays of the
requests that moved most). Exit 0 done, 1 --fail-over tripped (a grasp moved more than MM or was lost), 2 bad
input, 3 the oracle answered no request.
"""


def build_parser(side) -> argparse.ArgumentParser:
    p = CliParser(prog=PROG, description="Run the method again on recorded frames and compare the grasps.",
                epilog=EPILOG + side.KEY_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    side.add_arguments(p)
    p.add_argument("-v", "--verbose", action="store_true", help="log what the oracle does (retries, replies)")
    return p


def main(argv: list[str] | None = None) -> int:
    from shared.clients.demo import default_out

    side = method_side()
    args = build_parser(side).parse_args(argv)
    # Oracle retries log warnings; without -v only the results and error lines show.
    logging.basicConfig(level=logging.INFO if args.verbose else logging.ERROR, format="%(name)s: %(message)s")
    try:
        config = config_from_args(args, default_out=default_out("rereason"))
        with side.from_args(args) as reasoner:
            return rereason(config, reasoner)
    except OracleGraspError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
