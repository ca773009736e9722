"""What the control loop asks of perception, once per camera frame: the target's position in
the robot frame (REP-103: x forward, y left) [m] and whether it was seen. Analytic stages use
the true position they are handed; a stage over images ignores it and sees for itself."""

from __future__ import annotations

import math
from typing import Protocol

Est = tuple[float, float, bool]
"""One perception output: (x [m], y [m], valid)."""

NO_ESTIMATE: Est = (math.nan, math.nan, False)
"""What a stage delivers for a frame without an estimate."""


class PerceptionStage(Protocol):
    """A perception stage: called with the true target position (robot frame, [m])."""

    name: str

    def __call__(self, x: float, y: float) -> Est: ...
