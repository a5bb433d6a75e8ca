"""Import every reader module so it registers itself with :mod:`.base`.

Reader modules call ``register_reader((".cine",), CineSource)`` at import time.
"""

import importlib

for _mod in ("cine", "tiff", "folder", "opencv"):
    try:
        importlib.import_module(f"valvectl.video.sources.{_mod}")
    except ModuleNotFoundError as _exc:  # reader not written yet
        if _exc.name != f"valvectl.video.sources.{_mod}":
            raise
