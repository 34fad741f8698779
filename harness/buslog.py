"""Logging the bench's CAN bus with python-can's writers, and reading logs back.

The format follows the file's suffix, as ``can.Logger`` decides it: ``.log`` is
candump's ``-L`` format (``(t) channel ID#DATA``), ``.asc``, ``.blf``, ``.csv``,
``.db``, ``.trc``, ``.txt`` the others (``.mf4`` needs the asammdf package).

Timestamps: virtual seconds plus ``LOG_EPOCH_S`` (2000-01-01 00:00:00 UTC). The
can-utils tools take a first stamp of 0 for "no frame yet" (``log2asc`` then gives
every frame its own header, or shifts all later stamps by a second), so a log never
starts at 0: the virtual time of a frame is its stamp minus LOG_EPOCH_S
(``virtual_s()``), exact to the microsecond candump writes.

``read_log()`` reads any of these formats back, with an error naming the file and
the line for a bad candump line, and a warning (not an error) for a truncated last
line, the mark of a log whose writer was stopped, as can-utils' tools skip it.
"""
from __future__ import annotations

import io
import os
import sys
from pathlib import Path

import can

from .bench import Bench, Event
from .can_interface import frame_event_to_message

#: added to the virtual time in every log written (docs/can.md, "Logs")
LOG_EPOCH_S = 946_684_800.0
#: the suffixes python-can reads and writes without optional packages
FORMATS = (".asc", ".blf", ".csv", ".db", ".log", ".trc", ".txt")


HEX = frozenset("0123456789abcdefABCDEF")


class LogError(ValueError):
    """A log that cannot be read: one line naming the file (and the line) and why."""


def virtual_s(stamp: float) -> float:
    """A log's timestamp -> the bench's virtual seconds (stamps below the epoch are
    taken as virtual already: logs of older versions)."""
    return stamp - LOG_EPOCH_S if stamp >= LOG_EPOCH_S else stamp


def _suffix(path) -> str:
    suffixes = Path(path).suffixes
    if suffixes and suffixes[-1].lower() == ".gz" and len(suffixes) > 1:
        return suffixes[-2].lower()
    return Path(path).suffix.lower()


def _unsupported(path, exc: Exception, what: str) -> LogError:
    """python-can knows the format but lacks its optional package (asammdf for .mf4)."""
    suf = _suffix(path)
    need = "the asammdf package" if suf == ".mf4" else f"an optional package ({exc})"
    return LogError(f"{path}: python-can cannot {what} {suf} logs without {need}; "
                    f"use one of {' '.join(FORMATS)}")


def partial_name(path) -> str:
    """bus.log -> bus.partial.log: what an interrupted run leaves."""
    root, ext = os.path.splitext(os.fspath(path))
    return f"{root}.partial{ext}"


def read_log(path, warn=None):
    """The messages of a log in any python-can format (by suffix), as can.LogReader gives
    them; LogError for a file that cannot be read, naming the file and, for candump
    logs, the line. ``warn(text)`` gets the warnings (default: stderr)."""
    p = Path(path)
    warn = warn or (lambda text: print(f"warning: {text}", file=sys.stderr))
    if not p.exists():
        raise FileNotFoundError(f"log not found: {p}")
    if _suffix(p) == ".log":
        yield from _read_candump(p, warn)
        return
    try:
        reader = can.LogReader(str(p))
    except (NotImplementedError, ImportError) as exc:
        raise _unsupported(p, exc, "read") from None
    except ValueError as exc:                   # an unknown suffix
        raise LogError(f"{p}: {exc} (python-can reads {' '.join(FORMATS)})") from None
    except Exception as exc:                    # a reader that checks the header at once (BLF)
        raise LogError(f"{p}: not a readable {_suffix(p)} log: {type(exc).__name__}: {exc}") from None
    n = 0
    try:
        for msg in reader:
            n += 1
            yield msg
    except Exception as exc:        # python-can's readers raise many types on a damaged file
        raise LogError(f"{p}: not a readable {_suffix(p)} log (after {n} frames): "
                       f"{type(exc).__name__}: {exc}") from None
    finally:
        stop = getattr(reader, "stop", None)
        if stop:
            stop()
    if n == 0 and p.stat().st_size > 0:
        warn(f"{p}: no frame found in a file of {p.stat().st_size} bytes: is it a {_suffix(p)} log?")


def _read_candump(p: Path, warn):
    with open(p, "r", errors="replace") as f:
        lines = f.read().split("\n")
    last = len(lines)
    if lines and lines[-1] == "":
        lines.pop()                             # the final newline
        last = len(lines) + 1                   # ... so no line is unterminated
    for no, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            msgs = list(can.CanutilsLogReader(io.StringIO(line)))
            if len(msgs) != 1:
                raise ValueError("not one frame")
            data = line.split()[2].split("#", 1)[1]
            if data[:1] not in ("R", "r", "#") and (len(data) % 2 or any(c not in HEX for c in data)):
                raise ValueError(f"the data {data!r} is not whole hex bytes")
        except Exception as exc:                # python-can: ValueError, IndexError for bad fields
            if no == last:                      # unterminated, last: the writer was stopped mid-line
                warn(f"{p}:{no}: the last line is cut short ({line!r}), skipped")
                return
            raise LogError(f"{p}:{no}: not a candump -L line (\"(seconds) channel ID#DATA\"): {line!r}"
                           f" ({type(exc).__name__}: {exc})") from None
        yield msgs[0]


class BusLog:
    """Writes every frame on the bench's bus, whoever sends it, until closed."""

    def __init__(self, bench: Bench, path: str | os.PathLike, channel: str = "simbench"):
        self.path = os.fspath(path)
        try:
            self._writer = can.Logger(self.path)
        except (NotImplementedError, ImportError) as exc:
            raise _unsupported(self.path, exc, "write") from None
        except ValueError as exc:   # an unknown suffix
            raise LogError(f"{self.path}: {exc} (python-can writes {' '.join(FORMATS)})") from None
        self._bench = bench
        self._channel = channel
        self.frames = 0
        bench.add_listener(self._on_event)

    def _on_event(self, ev: Event) -> None:
        if ev.chip == "can" and ev.kind == "frame":
            msg = frame_event_to_message(ev, self._channel)
            msg.timestamp += LOG_EPOCH_S
            self._writer.on_message_received(msg)
            self.frames += 1

    def close(self) -> None:
        if self._writer is not None:
            self._bench.remove_listener(self._on_event)
            self._writer.stop()
            self._writer = None

    def mark_partial(self) -> str:
        """After an interrupted run: rename the closed log to <stem>.partial<suffix>
        (still the same format, by its suffix); returns the new path."""
        self.close()
        new = partial_name(self.path)
        os.replace(self.path, new)
        self.path = new
        return new

    def __enter__(self) -> "BusLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
