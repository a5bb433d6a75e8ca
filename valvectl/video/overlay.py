"""QA contact sheet: frames with the measured outline and the red / blue dS regions.

Pure: returns an RGB uint8 image array (written by :func:`valvectl.io.images.write_png`).
Red = opening gained against the reference frame, blue = opening lost (the paper's
Fig. 2a colours); the yellow line is the measured outline (coverage 0.5), the white
dotted line the reference outline. Each tile is labelled with its frame position and time
(s), the sheet ends with a legend of these colours, and with a known scale (mm per pixel)
every tile has a scale bar.
"""

from __future__ import annotations

import numpy as np

from valvectl.video.area import red_blue


def _to_u8(crop: np.ndarray, levels: tuple[float, float] | None = None) -> np.ndarray:
    a = crop.astype(np.float32)
    lo, hi = levels if levels is not None else np.percentile(a, [0.5, 99.5])
    if hi <= lo:
        hi = lo + 1
    return np.clip((a - lo) * (255.0 / (hi - lo)), 0, 255).astype(np.uint8)


def annotate(
    crop: np.ndarray,
    cov: np.ndarray | None,
    cov_ref: np.ndarray,
    *,
    label: str = "",
    scale: int = 2,
    levels: tuple[float, float] | None = None,
) -> np.ndarray:
    """One tile: grey frame crop with red/blue dS regions, outline and a label (RGB).
    ``levels``: grey range mapped to 0..255 (default: this crop's 0.5-99.5 percentiles)."""
    import cv2

    g = _to_u8(crop, levels)
    rgb = np.repeat(g[..., None], 3, axis=2).astype(np.float32)
    if cov is not None:
        red, blue = red_blue(cov, cov_ref)
        a = 0.6
        for w, colour in ((red, (230.0, 30.0, 30.0)), (blue, (30.0, 60.0, 235.0))):
            wa = (a * np.clip(w, 0, 1))[..., None]
            rgb = rgb * (1 - wa) + np.asarray(colour, np.float32) * wa
    rgb = np.clip(rgb, 0, 255).astype(np.uint8)
    if scale > 1:
        rgb = cv2.resize(rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)

    def big(c):
        return cv2.resize(
            c.astype(np.float32), (rgb.shape[1], rgb.shape[0]), interpolation=cv2.INTER_LINEAR
        )

    ref_m = (big(cov_ref) > 0.5).astype(np.uint8)
    cs, _ = cv2.findContours(ref_m, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    for c in cs:
        pts = c[::6]
        for p in pts:
            cv2.circle(rgb, (int(p[0][0]), int(p[0][1])), 0, (255, 255, 255), -1)
    if cov is not None:
        m = (big(cov) > 0.5).astype(np.uint8)
        cs, _ = cv2.findContours(m, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(rgb, cs, -1, (255, 230, 0), 1)
    if label:
        (tw, th), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1)
        cv2.rectangle(rgb, (0, 0), (tw + 8, th + 8), (0, 0, 0), -1)
        cv2.putText(
            rgb, label, (4, th + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA
        )
    return rgb


def _text(img: np.ndarray, text: str, org: tuple[int, int], colour=(255, 255, 255)) -> None:
    import cv2

    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1, cv2.LINE_AA)


def scale_bar(tile: np.ndarray, px_per_mm: float) -> None:
    """Draw a bar of a round length (0.1 ... 50 mm, about a quarter of the tile) with its
    length in mm at the tile's bottom right (in place; ``px_per_mm`` at the tile's size)."""
    import cv2

    h, w = tile.shape[:2]
    mm = next((v for v in (50, 20, 10, 5, 2, 1, 0.5, 0.2, 0.1) if v * px_per_mm <= w / 3), None)
    if mm is None:
        return
    n = int(round(mm * px_per_mm))
    x1, y = w - 6, h - 6
    cv2.rectangle(tile, (x1 - n - 2, y - 16), (x1 + 2, y + 3), (0, 0, 0), -1)
    cv2.line(tile, (x1 - n, y), (x1, y), (255, 255, 255), 2)
    _text(tile, f"{mm:g} mm", (x1 - n, y - 5))


def legend_strip(width: int) -> np.ndarray:
    """The colour key of the sheet as an RGB strip ``width`` pixels wide."""
    import cv2

    items = (
        ((230, 30, 30), "opening gained vs reference"),
        ((30, 60, 235), "opening lost"),
        ((255, 230, 0), "measured outline"),
        ((255, 255, 255), "reference outline"),
    )
    strip = np.full((22 * len(items) + 6, max(width, 240), 3), 40, np.uint8)
    for k, (colour, text) in enumerate(items):
        y = 6 + 22 * k
        cv2.rectangle(strip, (8, y + 2), (24, y + 14), colour, -1)
        _text(strip, text, (32, y + 13))
    return strip[:, :width] if width >= 240 else strip


def contact_sheet(tiles: list[np.ndarray], *, columns: int = 4, pad: int = 4) -> np.ndarray:
    """Tile equally sized RGB images into a grid (RGB uint8)."""
    if not tiles:
        return np.zeros((16, 16, 3), np.uint8)
    h, w = tiles[0].shape[:2]
    cols = min(columns, len(tiles))
    rows = -(-len(tiles) // cols)
    sheet = np.full((rows * (h + pad) + pad, cols * (w + pad) + pad, 3), 40, np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, cols)
        y, x = pad + r * (h + pad), pad + c * (w + pad)
        sheet[y : y + h, x : x + w] = t[:h, :w]
    return sheet


def overlay_sheet(result, *, columns: int = 4, mm_per_px: float | None = None) -> np.ndarray:
    """Contact sheet of the frames kept by :func:`valvectl.video.analyze.analyze`, with
    times in s, a legend and (``mm_per_px`` given) a scale bar on every tile."""
    kept = result.kept
    s_ref = result.setup.s_ref_px2
    index = {int(f): i for i, f in enumerate(result.frame)}
    tiles = []
    scale = 2 if result.setup.roi[2] < 200 else 1
    levels = None
    if kept:  # one grey stretch for the whole sheet (from the first kept frame)
        first = kept[min(kept)][0].astype(np.float32)
        levels = tuple(np.percentile(first, [0.5, 99.5]))
    for pos in sorted(kept):
        crop, cov, _mask = kept[pos]
        i = index.get(pos)
        lab = f"#{pos}" if i is None else f"#{pos} t={result.t[i]:.4f} s"
        if i is not None and np.isfinite(result.area_px2[i]):
            lab += f" S/S0={result.area_px2[i] / s_ref:.3f} dS/S0={result.dS_px2[i] / s_ref:.3f}"
        q = result.quality
        if i is not None and i < len(q) and q[i]:
            lab += f" FLAG {int(q[i])}"  # /video/quality bits (docs/video-analysis.md)
        tile = annotate(crop, cov, result.setup.cov_ref, label=lab, scale=scale, levels=levels)
        if mm_per_px is not None and mm_per_px > 0:
            scale_bar(tile, scale / mm_per_px)
        tiles.append(tile)
    sheet = contact_sheet(tiles, columns=columns)
    return np.vstack([sheet, legend_strip(sheet.shape[1])]) if tiles else sheet
