"""``oracle-grasp record``, ``oracle-grasp replay`` and ``oracle-grasp mcap info|recover|export``."""

from __future__ import annotations

import argparse
import datetime
import shlex
import socket
import sys
import time
from pathlib import Path

from shared.cli_parser import CliParser
from shared.errors import ConfigError, OracleGraspError, Stopped
from shared.logs import setup_logging
from shared.recording import well_known as wk
from shared.recording.writer import COMPRESSIONS


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging (-v: debug)")
    parser.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")


def _setup(args: argparse.Namespace) -> None:
    setup_logging(-1 if args.quiet else args.verbose)


def _fail(command: str, exc: Exception) -> int:
    if isinstance(exc, Stopped):
        return 0  # stopped before it was up: the log says so, like any stop
    print(f"oracle-grasp {command}: error: {exc}", file=sys.stderr)
    return 2 if isinstance(exc, ConfigError) else 1


# --------------------------------------------------------------------------- record


def record_parser() -> argparse.ArgumentParser:
    from shared.session import add_zenoh_arguments

    p = CliParser(
        prog="oracle-grasp record",
        description="Record every sample on the bus to MCAP: one channel per key, the Zenoh encoding and schema in "
                    "the channel metadata. Writes NAME.mcap.active, flushed every second, renamed to NAME.mcap when "
                    "stopped (Ctrl-C, SIGTERM, --duration). Leftover .active files in the output folder are "
                    "recovered first.")
    p.add_argument("-o", "--output", type=Path, help="output file NAME.mcap (default: recording_<UTC time>.mcap)")
    p.add_argument("--keys", nargs="+", metavar="KEYEXPR", help="key expressions to record (default: PREFIX/**)")
    p.add_argument("--exclude", nargs="+", default=[], metavar="KEYEXPR", help="key expressions to leave out")
    p.add_argument("--split-duration", type=float, metavar="S",
                   help="start a new file every S seconds: NAME_000.mcap, NAME_001.mcap, ...")
    p.add_argument("--compression", choices=list(COMPRESSIONS), default="zstd",
                   help="chunk compression (default: zstd, the smallest files; lz4 about half zstd's CPU on "
                        "noisy camera frames; none no compression CPU, the biggest files; bench/bench_record.py)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: until Ctrl-C/SIGTERM)")
    p.add_argument("--no-recover", action="store_true", help="leave leftover .active files alone")
    add_zenoh_arguments(p)
    _add_common(p)
    return p


def record_main(argv: list[str]) -> int:
    args = record_parser().parse_args(argv)
    _setup(args)
    try:
        return _record(args, argv)
    except OracleGraspError as exc:
        return _fail("record", exc)


def _record(args: argparse.Namespace, argv: list[str]) -> int:
    from shared.keys import Keys
    from shared.recording.errors import RecordingError
    from shared.recording.recorder import Recorder, RecorderConfig
    from shared.recording.recover import recover_leftovers
    from shared.recording.writer import RecordingWriter, WriterConfig
    from shared.session import AgentRuntime, settings_from_args

    settings = settings_from_args(args)
    started = datetime.datetime.now(datetime.timezone.utc)
    output = args.output or Path(f"recording_{started:%Y%m%d_%H%M%S}{wk.MCAP_SUFFIX}")
    if not output.parent.is_dir():
        raise ConfigError(f"-o {output}: the folder {output.parent} does not exist (create it first)")
    rec_config = RecorderConfig(keys=tuple(args.keys or [Keys(settings.prefix).everything()]), exclude=tuple(args.exclude))
    if args.duration is not None and args.duration <= 0:
        raise ConfigError(f"--duration {args.duration}: expected > 0 s")
    metadata = {
        "recorder_version": wk.package_version(), "host": socket.gethostname(),
        "start_time": started.isoformat(), "start_time_ns": str(time.time_ns()),
        "command_line": shlex.join(["oracle-grasp", "record", *argv]),
        "keys": " ".join(rec_config.keys), "exclude": " ".join(rec_config.exclude), "compression": args.compression,
    }
    writer_config = WriterConfig(path=output, compression=args.compression, split_duration_s=args.split_duration,
                                 metadata=metadata)
    if not args.no_recover:
        for result in recover_leftovers(output.parent):
            print(f"recovered {result.source} → {result.output} ({result.messages} messages)", file=sys.stderr)
    first = writer_config.file_path(0)
    for taken in (first, wk.active_path(first)):
        if taken.exists():  # said before joining the bus, not after
            raise RecordingError(f"{taken} exists: choose another output name (-o) or move it away")
    with AgentRuntime(role="recorder", settings=settings) as rt:
        with RecordingWriter(writer_config) as writer:
            with Recorder(rt.session, writer, config=rec_config, stop=rt.stop) as recorder:
                rt.wait(args.duration)
        for path in writer.paths:
            print(f"wrote {path}", file=sys.stderr)
    if recorder.error is not None:  # one line, exit 1: what failed, and what is left to recover
        left = f"; what was written is in {writer.abandoned}: oracle-grasp mcap recover {writer.abandoned} -o " \
               f"OTHER_DISK/{output.name}" if writer.abandoned is not None else ""
        print(f"oracle-grasp record: stopped: cannot write {output}: {_why(recorder.error)}{left}", file=sys.stderr)
        return 1
    return 0


def _why(exc: BaseException) -> str:
    return exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)


# --------------------------------------------------------------------------- replay


def _remap(text: str) -> tuple[str, str]:
    old, sep, new = text.partition("=")
    if not sep or not old or not new:
        raise argparse.ArgumentTypeError(f"{text!r}: expected OLD=NEW, e.g. oracle=replayed")
    return old, new


def replay_parser() -> argparse.ArgumentParser:
    from shared.session import add_zenoh_arguments

    p = CliParser(
        prog="oracle-grasp replay",
        description="Put a recording back on the bus: original keys, encodings, payloads and relative timing. "
                    "On a terminal, space pauses and resumes, q quits.")
    p.add_argument("files", nargs="+", type=Path, metavar="FILE", help="recording (the files of a split one in order)")
    p.add_argument("--rate", type=float, default=1.0, metavar="R", help="speed factor (default: 1 = as recorded)")
    p.add_argument("--loop", action="store_true", help="start over at the end, until stopped")
    p.add_argument("--start", type=float, default=0.0, metavar="S", help="skip the first S seconds")
    p.add_argument("--duration", type=float, metavar="S", help="play S seconds (from --start)")
    p.add_argument("--keys", nargs="+", default=[], metavar="KEYEXPR", help="replay only these keys")
    p.add_argument("--exclude", nargs="+", default=[], metavar="KEYEXPR", help="leave these keys out")
    p.add_argument("--remap", nargs="+", type=_remap, default=[], metavar="OLD=NEW",
                   help="rename key prefixes, e.g. oracle=replayed")
    p.add_argument("--paused", action="store_true", help="start paused (space to start)")
    p.add_argument("--serve", nargs="+", default=[], metavar="KEYEXPR",
                   help="also answer queries on these keys with the last sample replayed there, as their agent "
                        "did live, e.g. 'oracle/sim/*/model' for a reasoner with the annotation oracle")
    p.add_argument("--wait-subscribers", type=float, default=1.0, metavar="S",
                   help="wait up to S seconds for subscribers before playing (default: 1)")
    add_zenoh_arguments(p)
    _add_common(p)
    return p


def replay_main(argv: list[str]) -> int:
    args = replay_parser().parse_args(argv)
    _setup(args)
    try:
        return _replay(args)
    except OracleGraspError as exc:
        return _fail("replay", exc)


def _replay(args: argparse.Namespace) -> int:
    from shared.recording.replay import Replayer, ReplayConfig
    from shared.recording.terminal import KeyControl, ProgressLine
    from shared.session import AgentRuntime, settings_from_args

    config = ReplayConfig(rate=args.rate, loop=args.loop, start_s=args.start, duration_s=args.duration,
                          keys=tuple(args.keys), exclude=tuple(args.exclude), remap=tuple(args.remap),
                          paused=args.paused, wait_subscribers_s=args.wait_subscribers, serve=tuple(args.serve))
    from shared.recording.series import group_series

    # Said before joining the bus, not after; NAME.mcap stands for its split files.
    files = [f for recording in group_series(args.files) for f in recording]
    if args.paused and not KeyControl.available():
        raise ConfigError("--paused needs a terminal to resume from (space); without one, leave --paused out")
    progress = ProgressLine(enabled=not args.quiet)
    with AgentRuntime(role="replay", settings=settings_from_args(args)) as rt:
        replayer = Replayer(rt.session, files, config=config, stop=rt.stop,
                            on_progress=lambda stats, clock: progress.update(_progress_text(stats, clock, keys)))
        def on_key(char: str) -> None:
            if char == " ":
                replayer.clock.toggle()
                progress.update(_progress_text(replayer.stats, replayer.clock, keys), force=True)
            elif char in "qQ":
                rt.stop.set()
        with KeyControl(on_key) as keys:
            try:
                stats = replayer.run()
            finally:
                stopped = rt.stop.is_set()
                ended = "stopped" if stopped else "done"
                progress.update(_progress_text(replayer.stats, replayer.clock, keys, ended=ended), force=True)
                progress.close()
    if stats.published == 0 and not stopped:
        print("oracle-grasp replay: error: no message matched (check --keys, --exclude, --start, --duration "
              "against `oracle-grasp mcap info`)", file=sys.stderr)
        return 1
    print(f"replayed {stats.published} messages ({stats.loops} pass{'es' if stats.loops != 1 else ''})",
          file=sys.stderr)
    return 0


def _progress_text(stats, clock, keys, *, ended: str = "") -> str:
    position = max(0.0, (clock.position_ns() - stats.start_ns) / 1e9)
    total = max(0.0, (min(stats.end_ns, stats.recording_end_ns) - stats.start_ns) / 1e9)
    state = ended or ("PAUSED" if clock.paused else "playing")
    hint = "  (space: pause/resume, q: quit)" if keys.active and not ended else ""
    # A finished pass is counted in stats.loops; the one playing is not yet.
    passes = max(1, stats.loops) if ended else stats.loops + 1
    return (f"replay {state} {min(position, total):7.1f}/{total:.1f} s  x{clock.rate:g}  "
            f"{stats.published} msgs  pass {passes}{hint}")


# --------------------------------------------------------------------------- mcap tools


def mcap_parser() -> argparse.ArgumentParser:
    p = CliParser(prog="oracle-grasp mcap", description="Tools for the cell's MCAP recordings.")
    sub = p.add_subparsers(dest="tool", required=True, metavar="{info,recover,export}")
    info = sub.add_parser("info", help="duration, channels with counts, rates and schemas")
    info.add_argument("files", nargs="+", type=Path, metavar="FILE")
    rec = sub.add_parser("recover", help="turn a cut-short recording (NAME.mcap.active) into an indexed file")
    rec.add_argument("files", nargs="+", type=Path, metavar="FILE")
    rec.add_argument("-o", "--output", type=Path, help="output (one FILE only; default: NAME.mcap for "
                                                       "NAME.mcap.active, else NAME.recovered.mcap; a complete "
                                                       "FILE is only rewritten with -o)")
    exp = sub.add_parser("export", help="rewrite for Foxglove: images, annotations, joint states, transforms")
    exp.add_argument("files", nargs="+", type=Path, metavar="FILE",
                     help="one recording: a file, or the files of a split one (NAME_000.mcap ... or NAME.mcap for all)")
    exp.add_argument("--foxglove", type=Path, required=True, metavar="OUT.mcap", help="the file to write")
    for tool in (info, rec, exp):
        _add_common(tool)
    return p


def mcap_main(argv: list[str]) -> int:
    args = mcap_parser().parse_args(argv)
    _setup(args)
    try:
        return _MCAP_TOOLS[args.tool](args)
    except OracleGraspError as exc:
        return _fail(f"mcap {args.tool}", exc)


def _info(args: argparse.Namespace) -> int:
    from shared.recording.info import format_info, read_info

    print("\n\n".join(format_info(read_info(path)) for path in args.files))
    return 0


def _recover(args: argparse.Namespace) -> int:
    from shared.recording.recover import is_complete, recover

    if args.output is not None and len(args.files) != 1:
        raise ConfigError("recover -o OUT takes one FILE; without -o each FILE gets its own name")
    for path in args.files:
        if args.output is None and not path.name.endswith(wk.ACTIVE_SUFFIX) and is_complete(path):
            print(f"{path} is complete and indexed: it needs no recovery (-o OUT rewrites it all the same)")
            continue
        result = recover(path, output=args.output)
        print(f"{result.source} → {result.output}: {result.messages} messages on {result.channels} channels "
              f"({result.stopped_at})")
    return 0


def _export(args: argparse.Namespace) -> int:
    from shared.recording.export_foxglove import export_foxglove
    from shared.recording.series import group_series

    if not args.foxglove.parent.is_dir():
        raise ConfigError(f"--foxglove {args.foxglove}: the folder {args.foxglove.parent} does not exist")
    recordings = group_series(args.files)
    if len(recordings) != 1:
        raise ConfigError(f"export takes one recording; {len(recordings)} were named "
                          f"({', '.join(str(files[0]) for files in recordings)}): export each on its own")
    stats = export_foxglove(recordings[0], args.foxglove)
    for topic, count in sorted(stats.exported.items()):
        print(f"{topic:<48} {count:>8} msgs")
    if stats.skipped:
        print("left out: " + ", ".join(f"{name} ({count})" for name, count in sorted(stats.skipped.items())))
    print(f"wrote {args.foxglove}: {sum(stats.exported.values())} messages on {len(stats.exported)} topics")
    return 0


_MCAP_TOOLS = {"info": _info, "recover": _recover, "export": _export}
