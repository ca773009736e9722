"""Vision degradations: image noise on the rendered stereo pair, timing faults on the estimates.

Two kinds of stage, each a small callable object with its own numpy generator (spawned by the
caller, never the global ``np.random`` state):

* :class:`ImageNoise` — ``(left, right) -> (left, right)`` on H×W×3 (or H×W) uint8 images,
  applied between the renderer and :class:`~.pipeline.StereoPipeline`. The order follows a
  camera's: optics (Gaussian blur) → sensor (shot + read noise, in the rendered intensity) →
  ISP response (gamma, contrast, brightness; per camera) → 8-bit quantisation → JPEG.
* :class:`Latency`, :class:`FrameDrops` and :class:`Jitter` — ``(t, est) -> est`` on the
  perception *output* stream, one call per camera frame, ``est = (x, y, valid)`` (robot frame,
  [m]). :class:`Chain` composes them.

:class:`NoiseStages` holds every parameter (all off by default) and builds the stages from one
generator (:meth:`NoiseStages.build`). Everything off is an exact identity: the same objects
come back and no random numbers are drawn.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import Annotated, Any

import cv2
import numpy as np
from pydantic import Field, StrictFloat, StrictInt, field_validator, model_validator
from pydantic.dataclasses import dataclass

from stereotrack.perception.params import PARAMS
from stereotrack.perception.stage import NO_ESTIMATE, Est

Pair = tuple[float, float]
PerCamera = tuple[StrictFloat, StrictFloat]
"""A (left, right) value; a single number applies to both cameras."""
PositivePerCamera = tuple[Annotated[StrictFloat, Field(gt=0)], Annotated[StrictFloat, Field(gt=0)]]


@dataclass(frozen=True, config=PARAMS)
class NoiseStages:
    """Parameters of every vision-noise stage; the defaults switch everything off.

    Image (per camera where a (left, right) pair is given; a single number applies to both):

    Attributes:
        image_sigma: additive Gaussian (read) noise σ [grey levels], independent per pixel,
            channel and camera.
        shot_gain: shot noise gain g [grey levels]: variance g·I [grey levels²] at intensity
            I [grey levels] (Gaussian approximation of Poisson photon noise; the full-well
            electron count is 255/g).
        blur_sigma: Gaussian blur σ [px] (defocus / optics), applied before the noise.
        brightness: offset b [grey levels], (left, right).
        contrast: gain c [-], (left, right).
        gamma: exponent γ [-], (left, right). The response maps I to
            ``clip(round(c·255·(I/255)^γ + b), 0, 255)``.
        jpeg_quality: JPEG quality 1…100 of an encode/decode round trip; 0 = off.

    Timing (on the output stream, in camera frames):

    Attributes:
        latency_frames: the estimate of frame k is delivered at frame k + n (≥ 0).
        drop_p: long-run fraction of frames dropped (no estimate), 0 ≤ p < 1.
        drop_burst_p_stay: 0 → independent drops; > 0 → Gilbert–Elliott bursts, the probability
            that the frame after a dropped one is also dropped (mean burst length
            1/(1 − p_stay) frames).
        jitter_frames: camera-rate jitter J ≥ 0 [frames]: each frame reaches the controller
            after a random delay, uniform on [0, J) frame periods; see :class:`Jitter`.
    """

    image_sigma: StrictFloat = Field(0.0, ge=0, description="[grey levels] read noise σ")
    shot_gain: StrictFloat = Field(0.0, ge=0, description="[grey levels] shot noise gain g")
    blur_sigma: StrictFloat = Field(0.0, ge=0, description="[px] Gaussian blur σ")
    brightness: PerCamera = Field((0.0, 0.0), description="[grey levels] offset b, [left, right]")
    contrast: PositivePerCamera = Field((1.0, 1.0), description="[-] gain c, [left, right]")
    gamma: PositivePerCamera = Field((1.0, 1.0), description="[-] exponent γ, [left, right]")
    jpeg_quality: StrictInt = Field(0, ge=0, le=100, description="[-] 1…100; 0 = off")
    latency_frames: StrictInt = Field(0, ge=0, description="[camera frames] fixed delay")
    drop_p: StrictFloat = Field(0.0, ge=0, lt=1, description="[-] fraction of frames dropped")
    drop_burst_p_stay: StrictFloat = Field(
        0.0, ge=0, lt=1, description="[-] P(the frame after a dropped one is dropped too)"
    )
    jitter_frames: StrictFloat = Field(
        0.0, ge=0, le=100, description="[camera frames] delivery delay U[0, J)"
    )

    @field_validator("brightness", "contrast", "gamma", mode="before")
    @classmethod
    def _both_cameras(cls, value: Any) -> Any:
        """A single number applies to both cameras."""
        return (
            (value, value)
            if isinstance(value, int | float) and not isinstance(value, bool)
            else value
        )

    @model_validator(mode="after")
    def _reachable_drop_rate(self) -> NoiseStages:
        p, p_stay = self.drop_p, self.drop_burst_p_stay
        if p_stay > 0 and p * (1 - p_stay) > 1 - p:
            raise ValueError(
                f"drop_p: {p} is unreachable with drop_burst_p_stay {p_stay}: needs "
                f"drop_burst_p_stay >= {(2 * p - 1) / p:.3g}"
            )
        return self

    @property
    def image_enabled(self) -> bool:
        """Whether any image stage changes the pixels."""
        return (
            self.image_sigma > 0
            or self.shot_gain > 0
            or self.blur_sigma > 0
            or self.jpeg_quality > 0
            or any(_photometric_on(self, i) for i in (0, 1))
        )

    def build(
        self, rng: np.random.Generator
    ) -> tuple[ImageNoise | None, list[Latency | FrameDrops | Jitter]]:
        """The stages these parameters describe: (image stage or None, output stages in order).

        Children of ``rng`` are always spawned, in a fixed order (image, drops, jitter), whether
        or not the stages are on, so switching one stage on does not change another's stream
        (the jitter child was added later: ``spawn`` hands out children in sequence, so the
        first two are what they always were). The output stages run drops first (a frame lost
        at capture), then the fixed latency, then the jitter of the delivery.
        """
        image_rng, drop_rng = rng.spawn(2)
        (jitter_rng,) = rng.spawn(1)
        image = ImageNoise(self, image_rng) if self.image_enabled else None
        out: list[Latency | FrameDrops | Jitter] = []
        if self.drop_p > 0:
            out.append(FrameDrops(self.drop_p, self.drop_burst_p_stay, drop_rng))
        if self.latency_frames > 0:
            out.append(Latency(self.latency_frames))
        if self.jitter_frames > 0:
            out.append(Jitter(self.jitter_frames, jitter_rng))
        return image, out


def _photometric_on(cfg: NoiseStages, cam: int) -> bool:
    return cfg.brightness[cam] != 0 or cfg.contrast[cam] != 1 or cfg.gamma[cam] != 1  # type: ignore[index]


# --------------------------------------------------------------------------- image noise
class ImageNoise:
    """Camera-like degradation of a rectified stereo pair (see :class:`NoiseStages`).

    Args:
        cfg: the parameters. rng: this stage's own generator; the left image's noise is drawn
            before the right one's, so a given generator state gives the same pair.
    """

    name = "image_noise"

    def __init__(self, cfg: NoiseStages, rng: np.random.Generator) -> None:
        self.cfg, self.rng = cfg, rng
        self._response = [self._camera_response(i) for i in (0, 1)]

    def _camera_response(self, cam: int) -> tuple[float, float, float] | None:
        """(contrast, gamma, brightness) of camera ``cam`` (0 left, 1 right); None = identity."""
        if not _photometric_on(self.cfg, cam):
            return None
        c, g, b = self.cfg.contrast, self.cfg.gamma, self.cfg.brightness
        return c[cam], g[cam], b[cam]  # type: ignore[index]

    def _one(self, image: np.ndarray, cam: int) -> np.ndarray:
        cfg = self.cfg
        a = np.asarray(image)
        if a.dtype != np.uint8:
            raise ValueError(f"image: expected uint8, got {a.dtype}")
        v = a.astype(np.float32)
        if cfg.blur_sigma > 0:
            v = cv2.GaussianBlur(v, (0, 0), cfg.blur_sigma, borderType=cv2.BORDER_REFLECT_101)
        if cfg.image_sigma > 0 or cfg.shot_gain > 0:
            var = np.float32(cfg.image_sigma**2)
            if cfg.shot_gain > 0:
                var = var + np.float32(cfg.shot_gain) * np.maximum(v, 0.0)
            v = v + np.sqrt(var) * self.rng.standard_normal(v.shape, dtype=np.float32)
        resp = self._response[cam]
        if resp is not None:
            c, g, b = resp
            v = np.float32(c * 255.0) * np.power(np.clip(v, 0.0, 255.0) / 255.0, g) + b
        out = np.clip(np.rint(v), 0, 255).astype(np.uint8)
        if cfg.jpeg_quality > 0:
            out = jpeg_roundtrip(out, cfg.jpeg_quality)
        return out

    def __call__(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A degraded copy of the pair (the inputs themselves when every stage is off)."""
        if not self.cfg.image_enabled:
            return left, right
        return self._one(left, 0), self._one(right, 1)


def jpeg_roundtrip(image: np.ndarray, quality: int) -> np.ndarray:
    """Encode an RGB (H×W×3) or grey (H×W) uint8 image as JPEG at ``quality`` and decode it."""
    bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else image
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    flag = cv2.IMREAD_COLOR if image.ndim == 3 else cv2.IMREAD_GRAYSCALE
    dec = cv2.imdecode(buf, flag)
    return cv2.cvtColor(dec, cv2.COLOR_BGR2RGB) if image.ndim == 3 else dec


# --------------------------------------------------------------------------- timing faults
class Latency:
    """A fixed pipeline delay: the estimate of frame k comes out at frame k + ``n_frames``.

    The first ``n_frames`` calls deliver :data:`NO_ESTIMATE`. ``n_frames = 0`` is the identity.
    The delay is in frames, so in seconds it is ``n_frames / rates.perception``.
    """

    name = "latency"

    def __init__(self, n_frames: int) -> None:
        NoiseStages(latency_frames=n_frames)  # the parameter's rules are NoiseStages'
        self.n = n_frames
        self._buf: deque[Est] = deque(maxlen=n_frames + 1)

    def reset(self) -> None:
        """Forget the frames in flight."""
        self._buf.clear()

    def __call__(self, t: float, est: Est) -> Est:
        """t [s]: the frame time (unused). Returns the estimate of ``n_frames`` frames ago."""
        if self.n == 0:
            return est
        self._buf.append(est)
        return self._buf[0] if len(self._buf) > self.n else NO_ESTIMATE


class FrameDrops:
    """Lost camera frames: a dropped frame delivers :data:`NO_ESTIMATE`.

    ``burst_p_stay = 0``: each frame is dropped independently with probability ``p``.
    ``burst_p_stay > 0``: a Gilbert–Elliott channel (good = delivered, bad = dropped) with
    P(bad → bad) = ``burst_p_stay`` and P(good → bad) = p·(1 − p_stay)/(1 − p), whose
    stationary drop rate is ``p`` and whose bursts last 1/(1 − p_stay) frames on average. The
    chain starts in its stationary distribution. One uniform number is drawn per frame,
    whatever the estimate, so the drop pattern does not depend on what was seen.

    Args:
        p: long-run drop fraction, 0 ≤ p < 1. burst_p_stay: burst persistence, 0 ≤ · < 1.
        rng: this stage's own generator.
    """

    name = "frame_drops"

    def __init__(
        self, p: float, burst_p_stay: float = 0.0, rng: np.random.Generator | None = None
    ) -> None:
        NoiseStages(drop_p=p, drop_burst_p_stay=burst_p_stay)  # the rules are NoiseStages'
        if p > 0 and rng is None:
            raise ValueError("FrameDrops needs a generator when p > 0")
        self.p, self.p_stay, self.rng = float(p), float(burst_p_stay), rng
        self.p_enter = p * (1 - burst_p_stay) / (1 - p) if burst_p_stay > 0 else p
        self._bad: bool | None = None  # chain state; None before the first frame
        self.dropped = 0  # frames dropped so far
        self.frames = 0  # frames seen so far

    def __call__(self, t: float, est: Est) -> Est:
        """t [s]: the frame time (unused). Returns ``est``, or :data:`NO_ESTIMATE` if dropped."""
        if self.p == 0:
            return est
        u = float(self.rng.random())  # type: ignore[union-attr]
        if self.p_stay == 0 or self._bad is None:
            bad = u < self.p  # independent, or the chain's stationary start
        else:
            bad = u < (self.p_stay if self._bad else self.p_enter)
        self._bad = bad
        self.frames += 1
        if bad:
            self.dropped += 1
            return NO_ESTIMATE
        return est


class Jitter:
    """Camera-rate jitter: each frame reaches the controller after a random delay, so the
    interval between new frames varies and some control updates find no new frame.

    Frame k is captured at its nominal time and arrives d_k = U_k·J frame periods later, U_k
    uniform on [0, 1) (one number per frame). The nominal loop uses frame k within its own
    period, so a frame is usable at tick k + ⌊d_k⌋: late by less than a period costs nothing,
    later costs whole periods. At each tick the stage delivers the newest *captured* frame
    that has arrived (one overtaken by a newer frame is never delivered, as a driver keeping
    only the latest buffer does); when nothing newer has arrived it delivers the last frame
    again (a zero-order hold: the controller reuses a stale estimate, it does not see a
    dropout). Before the first arrival it delivers :data:`NO_ESTIMATE`.

    The age A of what is delivered (in frames; frames independent, away from the start) has
    P(A ≥ a) = ∏_{i=1..a} max(0, 1 − i/J): J ≤ 1 changes nothing, J = 2 makes half the
    updates stale by one frame (mean age 1/2), J = 3 gives mean age 8/9. J = 0 is the
    identity and draws nothing. ``age_sum`` and ``deliveries`` count the ages delivered
    (counters, so a long run accumulates nothing).

    Args:
        jitter_frames: J ≥ 0 [frame periods]. rng: this stage's own generator.
    """

    name = "jitter"

    def __init__(self, jitter_frames: float, rng: np.random.Generator | None = None) -> None:
        NoiseStages(jitter_frames=jitter_frames)  # the parameter's rules are NoiseStages'
        if jitter_frames > 0 and rng is None:
            raise ValueError("Jitter needs a generator when jitter_frames > 0")
        self.j, self.rng = float(jitter_frames), rng
        self._tick = -1
        self._pending: list[tuple[int, int, Est]] = []  # (arrival tick, frame index, estimate)
        self._last: tuple[int, Est] | None = None  # (frame index, estimate) delivered last
        self.age_sum = 0
        self.deliveries = 0

    def __call__(self, t: float, est: Est) -> Est:
        """t [s]: the frame time (unused); one call per camera frame."""
        if self.j == 0:
            return est
        self._tick += 1
        k = self._tick
        delay = math.floor(float(self.rng.random()) * self.j)  # type: ignore[union-attr]
        self._pending.append((k + delay, k, est))
        arrived = [p for p in self._pending if p[0] <= k]
        if arrived:
            newest = max(arrived, key=lambda p: p[1])
            if self._last is None or newest[1] > self._last[0]:
                self._last = (newest[1], newest[2])
            # what arrived is consumed; older frames still in flight are overtaken
            self._pending = [p for p in self._pending if p[0] > k and p[1] > self._last[0]]
        if self._last is None:
            return NO_ESTIMATE
        self.age_sum += k - self._last[0]
        self.deliveries += 1
        return self._last[1]


class Chain:
    """Output stages applied in order: ``Chain([a, b])(t, est) == b(t, a(t, est))``."""

    name = "chain"

    def __init__(self, stages: Sequence[Latency | FrameDrops | Jitter | Chain]) -> None:
        self.stages = list(stages)

    def __call__(self, t: float, est: Est) -> Est:
        for stage in self.stages:
            est = stage(t, est)
        return est

    def __bool__(self) -> bool:
        return bool(self.stages)
