"""Reader of the truth of synthetic identification trials (``valvectl synth trials``:
``truth.json``), for the figures and the report (the fit never reads it)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from valvectl.errors import DataError

PARAMS = ("omega", "zeta", "lam", "abar", "sigma", "tau_c_s")


def read_trials_truth(path: str | os.PathLike) -> dict:
    """``{"omega", "zeta", "lam", "abar", "sigma", "tau_c_s", "U0_star", "Q_star_mL_s",
    "fps", "trials": [{"name", "U0", "flow_mL_s", "t_close_s", "t_close_frame_s"}]}``
    (from t0: ``t_close_s`` the model's, ``t_close_frame_s`` the first closed frame's;
    NaN: the trial never closes)."""
    p = Path(path)
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
        out = {k: float(d["parameters"][k]) for k in PARAMS}
        out["U0_star"] = float(d["U0_star"])
        out["Q_star_mL_s"] = float(d["Q_star_mL_s"])
        out["fps"] = float(d["design"]["fps"])
        out["trials"] = [
            {
                "name": str(t["name"]),
                "U0": float(t["U0"]),
                "flow_mL_s": float(t["flow_mL_s"]),
                "t_close_s": _num(t.get("t_close_s")),
                "t_close_frame_s": _num(t.get("closure_frame_t_s")),
            }
            for t in d["trials"]
        ]
    except FileNotFoundError:
        raise DataError("trials truth file not found", path=p) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(
            f"cannot read the trials truth ({exc.__class__.__name__})", path=p
        ) from None
    except (KeyError, TypeError, ValueError) as exc:
        raise DataError(f"not a synth trials truth.json (missing or bad {exc})", path=p) from None
    return out


def _num(v) -> float:
    return math.nan if v is None else float(v)
