"""How the application layer talks back without printing: a :class:`Reporter` of
callbacks. The CLI passes one that writes to stderr (rich progress bars, ``warning:``
lines); library callers get :data:`SILENT`, or their own (e.g. collecting warnings)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass


def _noop(_msg: str) -> None:
    return None


@contextlib.contextmanager
def _no_progress(_total: float, _description: str) -> Iterator[Callable[..., None]]:
    yield lambda n=1: None


@dataclass(frozen=True)
class Reporter:
    """Callbacks for messages, warnings and progress.

    ``info(msg)``: a human message; ``warn(msg)``: something the user must know (an
    unreliable measurement, a fall-back); ``progress(total, description)``: a context
    manager yielding ``advance(n=1)``.
    """

    info: Callable[[str], None] = _noop
    warn: Callable[[str], None] = _noop
    progress: Callable[[float, str], contextlib.AbstractContextManager] = _no_progress


#: the default of every application function: says nothing
SILENT = Reporter()


class Collecting:
    """A reporter that keeps the messages and warnings (for tests and notebooks):
    pass ``c.reporter``; read ``c.infos`` and ``c.warnings``."""

    def __init__(self) -> None:
        self.infos: list[str] = []
        self.warnings: list[str] = []
        self.reporter = Reporter(info=self.infos.append, warn=self.warnings.append)
