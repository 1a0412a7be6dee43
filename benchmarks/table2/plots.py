"""The plots of Table 2's report (:mod:`benchmarks.ablation_report`): each row's seen and unseen success as bars
beside the paper's figures, and each row's validation curve.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from benchmarks.ablation_rows import ROWS

_BLUE, _ORANGE, _BLACK, _GREY = (200, 110, 30), (30, 140, 240), (0, 0, 0), (150, 150, 150)


def bar_plot(rows: dict[str, dict[str, Any]], path: Path) -> None:
    """Seen/unseen bars with standard errors; the paper's figures as black ticks."""
    keys = [k for k in ROWS if k in rows]
    w, h, left, bottom, top = max(720, 80 + 70 * len(keys)), 420, 60, 60, 40
    img = np.full((h, w, 3), 255, np.uint8)

    def y(v: float) -> int:
        return int(round(h - bottom - v * (h - bottom - top)))

    for v in np.linspace(0, 1, 6):
        cv2.line(img, (left, y(v)), (w - 10, y(v)), (225, 225, 225), 1)
        cv2.putText(img, f"{int(100 * v)}", (20, y(v) + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, _BLACK, 1)
    for i, key in enumerate(keys):
        r, x0 = rows[key], left + 20 + 70 * i
        for j, (name, color) in enumerate((("seen", _BLUE), ("unseen", _ORANGE))):
            p, se = r[name]["success"], r[name]["se"]
            xa = x0 + 24 * j
            cv2.rectangle(img, (xa, y(p)), (xa + 20, y(0)), color, -1)
            cv2.line(img, (xa + 10, y(min(p + se, 1))), (xa + 10, y(max(p - se, 0))), _BLACK, 1)
            if r.get("paper"):
                py = y(r["paper"][j] / 100)
                cv2.line(img, (xa - 2, py), (xa + 22, py), _BLACK, 2)
        cv2.putText(img, key, (x0 + 12, h - bottom + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, _BLACK, 1)
    cv2.putText(img, "instance success (%): seen (blue), unseen (orange), paper (black ticks)", (left, 24),
                cv2.FONT_HERSHEY_SIMPLEX, 0.45, _BLACK, 1)
    cv2.putText(img, "row", (left, h - 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, _BLACK, 1)
    cv2.imwrite(str(path), img)


def curve_plot(rows: dict[str, dict[str, Any]], path: Path) -> None:
    """Each row's seen-object validation success against training grasps."""
    w, h, left, bottom, top = 720, 420, 60, 50, 30
    img = np.full((h, w, 3), 255, np.uint8)
    max_g = max([p["grasps"] for r in rows.values() for p in r["curve"]] or [1])

    def to_px(g: float, v: float) -> tuple[int, int]:
        return (int(left + g / max_g * (w - left - 150)), int(round(h - bottom - v * (h - bottom - top))))

    for v in np.linspace(0, 1, 6):
        cv2.line(img, to_px(0, v), to_px(max_g, v), (225, 225, 225), 1)
        cv2.putText(img, f"{int(100 * v)}", (20, to_px(0, v)[1] + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, _BLACK, 1)
    for g in np.linspace(0, max_g, 5):
        x, y0 = to_px(g, 0)
        cv2.line(img, (x, y0), (x, y0 + 5), _BLACK, 1)
        cv2.putText(img, f"{int(g):,}", (x - 15, y0 + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.4, _BLACK, 1)
    cv2.putText(img, "training grasps", (left + 200, h - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.45, _BLACK, 1)
    rng = np.random.default_rng(3)
    for i, (key, r) in enumerate(rows.items()):
        color = tuple(int(c) for c in rng.integers(0, 200, 3))
        pts = [to_px(p["grasps"], p["val_success"]) for p in r["curve"]]
        for a, b in zip(pts, pts[1:], strict=False):
            cv2.line(img, a, b, color, 2)
        for p in pts:
            cv2.circle(img, p, 3, color, -1)
        cv2.putText(img, f"row {key}", (w - 140, top + 16 * i + 10), cv2.FONT_HERSHEY_SIMPLEX, 0.45, color, 1)
    cv2.putText(img, f"validation success on seen objects (%) against grasps (0 - {max_g})", (left, 20),
                cv2.FONT_HERSHEY_SIMPLEX, 0.45, _BLACK, 1)
    cv2.imwrite(str(path), img)


__all__ = ["bar_plot", "curve_plot"]
