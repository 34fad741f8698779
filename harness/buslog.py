"""Logging the bench's CAN bus with python-can's writers.

The format follows the file's suffix, as ``can.Logger`` decides it: ``.log`` is
candump's ``-L`` format (``(t) channel ID#DATA``), ``.asc``, ``.blf``, ``.csv``,
``.db``, ``.mf4``, ``.trc``, ``.txt`` the others. Timestamps are virtual seconds.
"""
from __future__ import annotations

import os

import can

from .bench import Bench, Event
from .can_interface import frame_event_to_message


def partial_name(path) -> str:
    """bus.log -> bus.partial.log: what an interrupted run leaves."""
    root, ext = os.path.splitext(os.fspath(path))
    return f"{root}.partial{ext}"


class BusLog:
    """Writes every frame on the bench's bus, whoever sends it, until closed."""

    def __init__(self, bench: Bench, path: str | os.PathLike, channel: str = "simbench"):
        self.path = os.fspath(path)
        try:
            self._writer = can.Logger(self.path)
        except ValueError as exc:   # an unknown suffix
            raise ValueError(f"{self.path}: {exc}") from None
        self._bench = bench
        self._channel = channel
        self.frames = 0
        bench.add_listener(self._on_event)

    def _on_event(self, ev: Event) -> None:
        if ev.chip == "can" and ev.kind == "frame":
            self._writer.on_message_received(frame_event_to_message(ev, self._channel))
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
