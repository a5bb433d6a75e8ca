"""Import every reader module so it registers itself with :mod:`.base`.

Reader modules call ``register_reader((".cine",), CineSource)`` at import time. All four
exist: an import error here is a real error and is raised.
"""

import importlib

for _mod in ("cine", "tiff", "folder", "opencv"):
    importlib.import_module(f"valvectl.video.sources.{_mod}")
