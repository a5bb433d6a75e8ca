"""Checkpoints of finished chunks, so an interrupted sweep resumes where it stopped.

Layout: a sidecar folder ``OUT.h5.partial/`` beside the output, holding

- ``KEY.json``: ``{"valvectl_checkpoint": 1, "key": sha256, "command": ..., "config": ...}``;
- one ``chunk-IU-R0-R1.npz`` per finished chunk (the chunk's result arrays, and the
  checkpoint key and chunk coordinates it was computed for), each written atomically
  (temporary file + rename), so a kill at any moment leaves only complete chunk files.
  Chunk files are written once the sweep has run :data:`CHECKPOINT_AFTER_S` seconds
  (3 s): the chunks finished before then are held in memory and written at that point,
  or at once on an interrupt; a sweep shorter than that writes none.

The key is the sha256 of the command name, the resolved configuration (every option
that changes a number; not ``--workers`` or ``--scheduler``) and the valvectl version.
A rerun with the same key reuses the finished chunks; a different key (any changed
parameter, or a new version) *removes* the old checkpoint and starts fresh. The folder
is removed once the final output has been written. Chunk files are read with
``allow_pickle=False`` (plain arrays only); a chunk file that cannot be read (damaged
disk, truncated by hand), that was computed under another key (a chunk copied in, or
written by a concurrent run of other parameters before the output lock existed), or
whose arrays do not have the chunk's shapes (a crafted file) is reported as a warning
naming it, removed and recomputed. A folder without ``KEY.json`` holding only chunk
files and temporaries (a run killed while removing or creating it) is ours: it is
cleared and the run starts fresh, never blocked. A folder at that path that is not a
valvectl checkpoint is never touched (``ConfigError``).

Two runs on one output are kept apart by the output lock
(:func:`valvectl.io.lock.output_lock`, taken by :func:`valvectl.app.runner.run_chunks`);
the per-chunk key is the second line of defence.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import shutil
import time
import zipfile
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from valvectl import __version__
from valvectl.errors import ConfigError
from valvectl.io.atomic import atomic_path, write_text_atomic
from valvectl.provenance import to_json

_MAGIC = "valvectl_checkpoint"
_CHUNK_RE = re.compile(r"chunk-\d+-\d+-\d+\.npz")
#: a chunk file declaring more arrays than this is damaged (ours hold one or two)
_MAX_ARRAYS = 64


def config_key(command: str, config: Mapping[str, Any]) -> str:
    """sha256 hex of ``command``, the resolved ``config`` (JSON, sorted keys) and the
    valvectl version."""
    payload = to_json({"command": command, "config": dict(config), "version": __version__})
    return hashlib.sha256(payload.encode()).hexdigest()


def checkpoint_dir(out: str | os.PathLike) -> Path:
    out = Path(out)
    return out.with_name(out.name + ".partial")


class ChunkCheckpoint:
    """Finished chunks of one output, keyed by :func:`config_key`.

    Parameters
    ----------
    out : path
        The final output file; the checkpoint is ``OUT.partial/`` beside it.
    command : str
        Command name (part of the key).
    config : mapping
        Resolved configuration (part of the key; stored for humans in ``KEY.json``).
    warn : callable, optional
        Called with the message about a damaged chunk (default: a ``RuntimeWarning``).
    """

    def __init__(
        self,
        out: str | os.PathLike,
        command: str,
        config: Mapping[str, Any],
        *,
        warn: Callable[[str], None] | None = None,
    ):
        self.dir = checkpoint_dir(out)
        self._warn_fn = warn
        self.key = config_key(command, config)
        self._meta = {
            _MAGIC: 1,
            "key": self.key,
            "command": command,
            "version": __version__,
            "config": json.loads(to_json(dict(config))),
        }
        self.reused = 0  # chunks taken from the checkpoint
        self.saved = 0  # chunks written by this run
        self.discarded = False  # an old checkpoint with another key was removed
        self.resumed = False  # a checkpoint with this key was found (maybe empty)
        self.keyless = False  # a keyless folder (a killed run's) was cleared
        self.rejected = 0  # chunk files refused (other key, wrong shape, damaged)

    def _warn(self, msg: str) -> None:
        if self._warn_fn is not None:
            self._warn_fn(msg)  # e.g. the application layer's Reporter.warn
            return
        import warnings

        warnings.warn(msg, RuntimeWarning, stacklevel=3)

    # -- folder -----------------------------------------------------------------
    def _is_ours(self) -> tuple[bool, str | None]:
        """(folder is a valvectl checkpoint, its key)."""
        kf = self.dir / "KEY.json"
        try:
            meta = json.loads(kf.read_text(encoding="utf-8"))
            if isinstance(meta, dict) and meta.get(_MAGIC) == 1:
                return True, str(meta.get("key"))
        except (OSError, ValueError, UnicodeDecodeError):
            pass
        # a folder killed before KEY.json was renamed in holds at most temporaries;
        # one killed while being removed (KEY.json gone first) holds chunk files too
        names = os.listdir(self.dir)
        return all(
            (n.startswith(".") and ".tmp" in n) or _CHUNK_RE.fullmatch(n) for n in names
        ), None

    def open(self) -> ChunkCheckpoint:
        """Create the folder, or keep it (same key) or clear it (other key)."""
        if self.dir.exists() and not self.dir.is_dir():
            raise ConfigError(
                "checkpoint path exists and is not a folder; remove it", path=self.dir
            )
        try:
            if self.dir.is_dir():
                ours, key = self._is_ours()
                if not ours:
                    raise ConfigError(
                        "folder exists but is not a valvectl checkpoint; remove or rename it",
                        path=self.dir,
                    )
                if key == self.key:
                    self.resumed = True
                    return self
                self.remove()
                self.discarded = key is not None
                self.keyless = key is None and not self.discarded
            self.dir.mkdir()
        except OSError as exc:
            raise ConfigError(
                f"cannot create the checkpoint folder here "
                f"({exc.strerror or exc}); choose a writable --out folder "
                "or give --no-checkpoint",
                path=self.dir,
            ) from None
        write_text_atomic(self.dir / "KEY.json", json.dumps(self._meta, indent=1))
        return self

    def remove(self) -> None:
        """Delete the checkpoint folder (only if it is one of ours)."""
        if not self.dir.is_dir():
            return
        ours, _ = self._is_ours()
        if not ours:
            raise ConfigError("folder is not a valvectl checkpoint; not removing it", path=self.dir)
        shutil.rmtree(self.dir)

    # -- chunks -----------------------------------------------------------------
    def _file(self, chunk) -> Path:
        return self.dir / f"chunk-{int(chunk.iu)}-{int(chunk.r0)}-{int(chunk.r1)}.npz"

    def finished(self) -> int:
        """Number of chunk files present."""
        if not self.dir.is_dir():
            return 0
        return sum(1 for n in os.listdir(self.dir) if _CHUNK_RE.fullmatch(n))

    def _reject(self, p: Path, why: str) -> None:
        self.rejected += 1
        self._warn(f"{p}: {why}; recomputing it")
        with contextlib.suppress(OSError):
            p.unlink()

    def load(
        self, chunk, shapes: Sequence[tuple[int, ...]] | None = None
    ) -> tuple[np.ndarray, ...] | None:
        """The saved result of ``chunk`` (tuple of arrays), or None (absent, unreadable,
        of another key or chunk, or -- when ``shapes`` is given -- not of those shapes;
        the file is then removed with a warning and the chunk recomputed)."""
        p = self._file(chunk)
        if not p.is_file():
            return None
        try:
            # our own handle: np.load on a path leaks its handle when the zip is damaged
            with open(p, "rb") as fh, np.load(fh, allow_pickle=False) as z:
                n = int(z["n"])
                if n > _MAX_ARRAYS:
                    raise ValueError(f"declares {n} arrays")
                key = str(z["key"][()]) if "key" in z.files else None
                where = tuple(int(v) for v in z["chunk"]) if "chunk" in z.files else None
                arrays = tuple(np.array(z[f"a{i}"]) for i in range(n))
        except (
            zipfile.BadZipFile,
            zlib.error,
            ValueError,
            EOFError,
            KeyError,
            TypeError,
            IndexError,
        ) as exc:  # damage; OS / memory errors propagate
            # atomic writes cannot leave a partial chunk, but a disk or a user can:
            # say so, drop it and let the chunk be recomputed (never block the rerun)
            detail = str(exc).splitlines()[0][:120] if str(exc) else ""
            self._reject(
                p,
                f"unreadable checkpoint chunk ({exc.__class__.__name__}"
                f"{': ' + detail if detail else ''})",
            )
            return None
        if key != self.key:
            self._reject(
                p,
                "checkpoint chunk of other parameters (its key is "
                f"{'missing' if key is None else key[:12] + '...'}, this "
                f"run's {self.key[:12]}...)",
            )
            return None
        if where != _coords(chunk):
            self._reject(p, f"checkpoint chunk computed for another chunk ({where})")
            return None
        if shapes is not None:
            got = tuple(a.shape for a in arrays)
            want = tuple(tuple(s) for s in shapes)
            if got != want or not all(np.issubdtype(a.dtype, np.number) for a in arrays):
                self._reject(
                    p,
                    f"checkpoint chunk of the wrong shape or type (arrays "
                    f"{got} {[str(a.dtype) for a in arrays]}, expected {want})",
                )
                return None
        return arrays

    def save(self, chunk, result: Sequence[np.ndarray] | np.ndarray) -> None:
        """Write ``chunk``'s result atomically, with this checkpoint's key and the
        chunk's coordinates."""
        arrays = result if isinstance(result, tuple | list) else (result,)
        data = {f"a{i}": np.asarray(a) for i, a in enumerate(arrays)}
        with atomic_path(self._file(chunk)) as tmp, open(tmp, "wb") as fh:
            np.savez(
                fh,
                n=np.int64(len(arrays)),
                key=np.str_(self.key),
                chunk=np.asarray(_coords(chunk), dtype=np.int64),
                **data,
            )
        self.saved += 1


def _coords(chunk) -> tuple[int, int, int]:
    return (int(chunk.iu), int(chunk.r0), int(chunk.r1))


#: finished chunks are written to the checkpoint only once the sweep has run this long
#: (s; ``VALVECTL_CHECKPOINT_AFTER`` overrides): a short sweep writes no chunk files (32
#: of them were ~0.1 s of a 1 s ``simulate``). Chunks held back are written at once when
#: the sweep is interrupted (Ctrl-C, an error). They are written when the first chunk
#: finishes after this time, so a hard kill (SIGKILL, power loss) before then loses
#: them: this long plus the chunks running at that moment (docs/scale.md).
CHECKPOINT_AFTER_S = 3.0
CHECKPOINT_AFTER_ENV = "VALVECTL_CHECKPOINT_AFTER"


def checkpoint_after() -> float:
    """:data:`CHECKPOINT_AFTER_S`, or the seconds in ``VALVECTL_CHECKPOINT_AFTER``."""
    v = os.environ.get(CHECKPOINT_AFTER_ENV, "").strip()
    if not v:
        return CHECKPOINT_AFTER_S
    try:
        s = float(v)
    except ValueError:
        s = math.nan
    if not (math.isfinite(s) and s >= 0):
        from valvectl.errors import ConfigError

        raise ConfigError(
            f"environment variable {CHECKPOINT_AFTER_ENV}={v!r}: expected seconds >= 0 "
            "(0: a chunk file for every chunk at once)"
        )
    return s


def checkpointed(
    executor: Callable,
    ckpt: ChunkCheckpoint,
    *,
    unpack_single: bool = False,
    shapes: Callable[[Any], Sequence[tuple[int, ...]]] | None = None,
) -> Callable:
    """Wrap an executor: chunks found in ``ckpt`` are yielded from it (counted in
    ``ckpt.reused``), the others run on ``executor`` and are saved as they finish --
    after the first :func:`checkpoint_after` seconds (those chunks are saved then, or
    at once when the sweep is interrupted).
    ``shapes(chunk)``: the shapes of a chunk's result arrays (a saved chunk of other
    shapes is recomputed)."""

    def run(func: Callable, job: Any, chunks: Sequence) -> Iterator:
        todo = []
        for c in chunks:
            r = ckpt.load(c, None if shapes is None else shapes(c))
            if r is None:
                todo.append(c)
                continue
            ckpt.reused += 1
            yield c, (r[0] if unpack_single and len(r) == 1 else r)
        # the first CHECKPOINT_AFTER_S seconds' chunks are held back, then written
        after = checkpoint_after()
        t0 = time.monotonic()
        pending: list | None = []
        complete = False
        try:
            for c, r in executor(func, job, todo):
                if pending is not None and time.monotonic() - t0 >= after:
                    for pc, pr in pending:
                        ckpt.save(pc, pr)
                    pending = None
                if pending is None:
                    ckpt.save(c, r)
                else:
                    pending.append((c, r))
                yield c, r
            complete = True
        finally:  # interrupted (Ctrl-C, an error, the consumer gone): keep what is done
            if not complete and pending:
                for pc, pr in pending:
                    ckpt.save(pc, pr)

    return run


@contextlib.contextmanager
def maybe_checkpoint(
    out: str | os.PathLike | None,
    command: str,
    config: Mapping[str, Any],
    enabled: bool = True,
    *,
    warn: Callable[[str], None] | None = None,
) -> Iterator[ChunkCheckpoint | None]:
    """``ChunkCheckpoint(...).open()`` or None (no output path / disabled)."""
    if out is None or not enabled:
        yield None
        return
    yield ChunkCheckpoint(out, command, config, warn=warn).open()
