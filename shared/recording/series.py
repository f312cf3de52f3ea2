"""Recordings as series of files, read as one stream of messages.

``record --split-duration`` writes ``NAME_000.mcap``, ``NAME_001.mcap``, ...:
one recording in several files. :func:`group_series` turns the paths a user
names into recordings: the split files of one NAME together, in index order
(``NAME.mcap`` that is not there stands for its split files), every other
file on its own. :func:`read_messages` reads the files of one recording in
log-time order across them, so a consumer never sees where a file ended.
Replay, ``mcap export`` and re-reasoning read recordings through here.
"""

from __future__ import annotations

import heapq
import re
from collections.abc import Iterable, Iterator
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message

from shared.errors import ConfigError
from shared.recording import well_known as wk
from shared.recording.errors import RecordingError

# NAME_000.mcap: the writer's split naming (WriterConfig.file_path).
_SPLIT = re.compile(r"^(?P<stem>.+)_(?P<index>\d{3,})" + re.escape(wk.MCAP_SUFFIX) + "$")
Item = tuple[Path, Channel, Message]


def split_files(path: Path) -> list[Path]:
    """The files of the split recording ``path`` names (``cell.mcap`` → ``cell_000.mcap``, ...), index
    order; [] when there are none."""
    path = Path(path)
    if path.suffix != wk.MCAP_SUFFIX or not path.parent.is_dir():
        return []
    found = [(int(m["index"]), p) for p in path.parent.iterdir()
             if (m := _SPLIT.match(p.name)) is not None and m["stem"] == path.stem and p.is_file()]
    return [p for _, p in sorted(found)]


def group_series(paths: Iterable[Path]) -> list[list[Path]]:
    """The recordings among ``paths``: each a list of files in order. The split
    files of one NAME named together make one recording; ``NAME.mcap`` that does
    not exist stands for its split files. Raises ConfigError for a path that is
    neither a file nor the name of a split recording."""
    groups: dict[Path, list[Path]] = {}
    for path in map(Path, paths):
        match = _SPLIT.match(path.name)
        if path.is_file():
            key = path.with_name(match["stem"] + wk.MCAP_SUFFIX) if match else path
            files = [path]
        else:
            files = split_files(path)
            if not files:
                raise ConfigError(f"{path}: no such file (nor {path.stem}_000{wk.MCAP_SUFFIX}, ... beside it)")
            key = path
        group = groups.setdefault(key.resolve(), [])
        group += [f for f in files if f not in group]
    return [sorted(files, key=_index) for files in groups.values()]


def _index(path: Path) -> int:
    match = _SPLIT.match(path.name)
    return int(match["index"]) if match else -1


def read_messages(files: Iterable[Path], *, start_ns: int | None = None,
                  end_ns: int | None = None) -> Iterator[Item]:
    """Every message of ``files`` (one recording) as (file, channel, message), in
    log-time order across the files, within [start_ns, end_ns). Raises
    RecordingError for a file that cannot be read."""
    streams = [_messages(Path(f), start_ns=start_ns, end_ns=end_ns) for f in files]
    if len(streams) == 1:
        yield from streams[0]
    else:
        yield from heapq.merge(*streams, key=lambda item: item[2].log_time)


def _messages(path: Path, *, start_ns: int | None, end_ns: int | None) -> Iterator[Item]:
    try:
        with open(path, "rb") as stream:
            for _, channel, message in make_reader(stream).iter_messages(
                    log_time_order=True, starting_at=start_ns, ending_before=end_ns):
                yield path, channel, message
    except (OSError, McapError, ValueError) as exc:
        raise RecordingError(f"{path}: unreadable ({exc}); if it was cut short, run "
                             f"`oracle-grasp mcap recover {path}` first") from exc
