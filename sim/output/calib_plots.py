"""``stereotrack calibrate --plot``: per-pair reprojection errors and a rectified pair with
epipolar lines, beside the calibration file."""

from __future__ import annotations

from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from stereotrack.perception.calib import Rectifier
from stereotrack.perception.calib.chessboard import CalibrationResult

_LINE_COLOURS = ((0, 255, 0), (255, 0, 255), (0, 200, 255))  # BGR


def plot_calibration(result: CalibrationResult, out_dir: Path) -> list[Path]:
    """Write ``calib_errors.png`` (left and right RMS error of every pair, dropped pairs and
    the overall RMS marked) and ``calib_rectified.png`` (the used pair with the median error,
    rectified side by side, with horizontal epipolar lines: a feature sits on the same line in
    both images when the calibration is right). Returns the paths written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    rated = [p for p in result.pairs if p.status in ("used", "dropped")]
    x = np.arange(len(rated))
    fig, ax = plt.subplots(figsize=(max(6.4, 0.35 * len(rated) + 2), 3.8))
    w = 0.4
    ax.bar(x - w / 2, [p.error_left for p in rated], w, label="left", color="tab:blue")
    ax.bar(x + w / 2, [p.error_right for p in rated], w, label="right", color="tab:orange")
    for k, p in enumerate(rated):
        if p.status == "dropped":
            ax.annotate("dropped", (k, max(p.error_left, p.error_right)), ha="center",
                        va="bottom", fontsize=7, color="tab:red")  # fmt: skip
    ax.axhline(result.rms, color="k", ls="--", lw=1, label=f"RMS {result.rms:.3f} px")
    ax.set_xticks(x, [p.name for p in rated], rotation=90, fontsize=7)
    ax.set_ylabel("reprojection error [px]")
    ax.set_title(f"{len(result.used)} pairs used, {len(result.dropped)} dropped, "
                 f"{len(result.skipped)} without a board")  # fmt: skip
    ax.legend(fontsize=8)
    fig.tight_layout()
    errors_png = out_dir / "calib_errors.png"
    fig.savefig(errors_png, dpi=110)
    plt.close(fig)

    used = sorted(result.used, key=lambda p: p.error)
    pair = used[len(used) // 2]
    left = cv2.imread(str(pair.left), cv2.IMREAD_COLOR)
    right = cv2.imread(str(pair.right), cv2.IMREAD_COLOR)
    rl, rr = Rectifier(result.calibration).rectify(left, right)
    both = np.ascontiguousarray(np.hstack([rl, rr]))
    h = both.shape[0]
    step = max(8, h // 20)
    for k, y in enumerate(range(step // 2, h, step)):
        cv2.line(both, (0, y), (both.shape[1] - 1, y), _LINE_COLOURS[k % 3], 1, cv2.LINE_AA)
    cv2.putText(both, f"pair {pair.name}: rectified, epipolar lines", (6, 18),
                cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)  # fmt: skip
    rectified_png = out_dir / "calib_rectified.png"
    if not cv2.imwrite(str(rectified_png), both):
        raise OSError(f"{rectified_png}: OpenCV could not write the image")
    return [errors_png, rectified_png]
