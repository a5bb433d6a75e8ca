"""Frame sources: one lazy, sequential interface over every supported format.

``open_source(path)`` picks the reader from the file (see :mod:`.base`).
"""

from valvectl.video.sources.base import ArraySource, FrameSource, open_source, refuse_output_into

__all__ = ["ArraySource", "FrameSource", "open_source", "refuse_output_into"]
