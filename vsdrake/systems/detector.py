"""Feature detectors: colour image -> target features and their visibility, one image per
frame (the coloured discs, :class:`DiscDetector`; an AprilTag's corners, :class:`TagDetector`)."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem, ValueProducer
from pydrake.systems.sensors import ImageRgba8U

from vsdrake.geometry.distortion import as_coefficients, is_zero
from vsdrake.vision.apriltag import DetectorSettings, observe_tag, tag_roi
from vsdrake.vision.discs import (
    DetectionParams,
    correct_perspective_bias,
    detect_discs,
    image_to_pixels,
    pixel_camera,
    pixels_to_image,
)

__all__ = ["DiscDetector", "TagDetector", "Detection", "NO_FRAME"]

#: ``Detection.frame`` before the first image.
NO_FRAME = -1


@dataclass(frozen=True)
class Detection:
    """One detected image: what the detector holds in its state between two frames.

    Attributes
    ----------
    frame : int
        The camera frame ``k`` the image was taken at (:data:`NO_FRAME`: none yet).
    features : (2N,) array
        Disc centroids in K's image coordinates ``[u1, v1, ...]`` (NaN where not visible).
    visible : (N,) array
        1.0 for a disc found whole, else 0.0.
    X_WC : pydrake.math.RigidTransform
        The camera pose the image was taken at.
    """

    frame: int
    features: np.ndarray
    visible: np.ndarray
    X_WC: RigidTransform


class _ImageDetector(LeafSystem):
    """A detector's ports, its held detection (in the Context) and its frame times (see
    :class:`DiscDetector`). Subclasses define ``detect(rgba, previous) -> (features (2N,),
    visible (N,))``, ``previous`` being the held :class:`Detection` of the last frame."""

    def __init__(self, n: int, image_bounds, pixel_size, period_s: float | None = None):
        super().__init__()
        self._period = None if period_s is None else float(period_s)
        self._bounds = np.asarray(image_bounds, dtype=float)
        self._pixel = float(pixel_size)
        self.frame_times_s: list[tuple[float, float]] = []
        self._image = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U())
        )
        self._pose = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        none = Detection(NO_FRAME, np.full(2 * n, np.nan), np.zeros(n), RigidTransform())
        self._held = self.DeclareAbstractState(AbstractValue.Make(none))
        self._now = self.DeclareCacheEntry(  # the detection of the current image
            "detection",
            ValueProducer(allocate=AbstractValue.Make(none).Clone, calc=self._calc_now),
            {self._image.ticket(), self._pose.ticket(), self.abstract_state_ticket(self._held)},
        )
        if self._period is not None:
            self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._sample)
        self.DeclareVectorOutputPort("features", 2 * n, self._calc_features)
        self.DeclareVectorOutputPort("visible", n, self._calc_visible)
        self.DeclareAbstractOutputPort(
            "X_WC_image", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose)

    @property
    def image_bounds(self) -> np.ndarray:
        """(2, 2) image bounds in K's units."""
        return self._bounds.copy()

    @property
    def pixel_size(self) -> float:
        """K's image units per pixel."""
        return self._pixel

    def detect(self, rgba: np.ndarray, previous: Detection | None = None):
        raise NotImplementedError  # pragma: no cover - defined by the subclasses

    def frame_at(self, t: float) -> int:
        """The camera frame ``k`` whose image is held at time ``t`` [s] (``t_k <= t <
        t_{k+1}``, to a millionth of a period); None without a period."""
        return None if self._period is None else int(np.floor(t / self._period + 1e-6))

    def held(self, context) -> Detection:
        """The detection the state holds (the last frame's, :data:`NO_FRAME` before any)."""
        return context.get_abstract_state(self._held).get_value()

    def _calc_now(self, context, value) -> None:
        X_WC = self._pose.Eval(context) if self._pose.HasValue(context) else RigidTransform()
        t0 = time.perf_counter()
        image = self._image.Eval(context)
        t1 = time.perf_counter()
        features, visible = self.detect(np.asarray(image.data), self.held(context))
        self.frame_times_s.append((t1 - t0, time.perf_counter() - t1))
        value.set_value(Detection(NO_FRAME, features, visible, RigidTransform(X_WC)))

    def _sample(self, context, state) -> None:
        """The periodic update at ``t_k``: hold the detection of frame ``k``."""
        now = replace(self._now.Eval(context), frame=self.frame_at(context.get_time()))
        state.get_mutable_abstract_state(self._held).set_value(now)

    def _current(self, context) -> Detection:
        """The held detection within its frame; the current image's otherwise (at a frame
        instant before the update, or without a period)."""
        frame = self.frame_at(context.get_time())
        if frame is not None:
            held = self.held(context)
            if held.frame == frame:
                return held
        return self._now.Eval(context)

    def _calc_features(self, context, output) -> None:
        output.SetFromVector(self._current(context).features)

    def _calc_visible(self, context, output) -> None:
        output.SetFromVector(self._current(context).visible)

    def _calc_pose(self, context, output) -> None:
        output.set_value(self._current(context).X_WC)


class DiscDetector(_ImageDetector):
    """Finds the target's coloured discs in a colour image (:mod:`vsdrake.vision.discs`).

    .. pydrake_system::

        name: DiscDetector
        input_ports:
        - color_image
        - X_WC
        output_ports:
        - features
        - visible
        - X_WC_image

    - ``color_image`` (abstract ``ImageRgba8U``): the rendered image.
    - ``X_WC`` (abstract ``RigidTransform``, optional): the camera pose the image is rendered
      at (only passed on to ``X_WC_image``).
    - ``features`` (2N): disc centroids in K's image coordinates ``[u1, v1, ...]`` (NaN where
      not visible).
    - ``visible`` (N): 1 for a disc found whole (see :func:`~vsdrake.vision.discs.detect_discs`).
    - ``X_WC_image`` (abstract ``RigidTransform``): the pose the image was taken at (for the
      ground truth of the same frame).

    With ``period_s`` it is a sampled camera: it takes one image per frame ``k`` at
    ``t_k = k period_s`` and holds it until ``t_{k+1}``. The held :class:`Detection` is an
    abstract state, stored by a periodic unrestricted update at ``t_k``; the outputs read it.
    At ``t_k`` itself the frame's image is that instant's: Drake handles the publish events of
    an instant (the loggers) before its updates, and computes all unrestricted updates of the
    instant (the stop rule's) from the state before any of them, so until the hold is updated
    the outputs give the detection of the current image (a cache entry of the image input,
    which the update then stores: one render and detection per frame). The discrete updates
    at ``t_k`` (the controller) read the stored detection of frame ``k``: every system of the
    loop sees the image of frame ``k`` at ``t_k``. Without ``period_s`` the outputs are the
    detection of the current image (one render per pose).

    Parameters
    ----------
    colours : (N, 3) array
        Disc colours in point order.
    image_bounds : (2, 2) array
        Image bounds in K's units.
    pixel_size : float
        K's units per pixel.
    centres_O : (N, 2) array, optional
        Disc centres on the board; with ``radius_O`` they enable the perspective-bias
        correction (:func:`~vsdrake.vision.discs.correct_perspective_bias`).
    radius_O : float, optional
        Disc radius on the board (same units as ``centres_O``).
    params : DetectionParams, optional
        Detection thresholds.
    period_s : float, optional
        Camera frame period [s], or None (no sampling: see above).

    Attributes
    ----------
    frame_times_s : list of (float, float)
        ``(render_s, detect_s)`` wall times of every image rendered and detected (timing
        diagnostics only, outside the Context: the simulation never reads them).
    """

    def __init__(self, colours, image_bounds, pixel_size, *, centres_O=None, radius_O=None,
                 params: DetectionParams | None = None, period_s: float | None = None):
        self._colours = np.asarray(colours, dtype=float)
        self._centres = None if centres_O is None else np.asarray(centres_O, float)[:, :2]
        self._radius = radius_O
        self._params = params or DetectionParams()
        super().__init__(len(self._colours), image_bounds, pixel_size, period_s)

    def detect(self, rgba: np.ndarray, previous: Detection | None = None):
        """Detect the discs of one image.

        Parameters
        ----------
        rgba : (H, W, 4) array
            The image, uint8.
        previous : Detection, optional
            The last frame's (unused: every image is searched whole).

        Returns
        -------
        features : numpy.ndarray
            (2N,) centroids in K's image coordinates (NaN where not visible).
        visible : numpy.ndarray
            (N,) 1.0 for a disc found whole, else 0.0.
        """
        centroids, visible, _ = detect_discs(rgba, self._colours, self._params)
        if self._centres is not None and self._radius is not None:
            centroids = correct_perspective_bias(centroids, visible, self._centres, self._radius)
        features = pixels_to_image(centroids, self._bounds, self._pixel)
        return features.ravel(), visible.astype(float)


#: Pixel coordinates of this module's features (the disc centroids: the top-left corner of
#: the image at (0, 0)) minus OpenCV's (the centre of the top-left pixel at (0, 0)) [px].
_OPENCV_TO_CORNER_ORIGIN = 0.5


def _opencv_lens(K, coeffs, image_bounds, pixel_size) -> tuple:
    """``(K_px, coeffs)`` for :func:`~vsdrake.vision.apriltag.observe_tag` (pixel intrinsics
    in OpenCV's convention), or ``(None, None)`` without a lens."""
    if coeffs is None or is_zero(coeffs):
        return None, None
    if K is None:
        raise ValueError("TagDetector: distortion given without K")
    K_px = pixel_camera(K, image_bounds, pixel_size)[0]
    K_px[:2, 2] -= _OPENCV_TO_CORNER_ORIGIN
    return K_px, as_coefficients(coeffs)


class TagDetector(_ImageDetector):
    """Finds the target AprilTag's 4 corners in a colour image
    (:func:`vsdrake.vision.apriltag.observe_tag`).

    .. pydrake_system::

        name: TagDetector
        input_ports:
        - color_image
        - X_WC
        output_ports:
        - features
        - visible
        - X_WC_image

    Ports as :class:`DiscDetector`'s (N = 4): ``features`` are the black square's corners
    top-left, top-right, bottom-right, bottom-left as printed, in K's image coordinates;
    ``visible`` is 1 for all four or 0 for all four (a wrong id, two tags of the id, a tag
    cut by the image border or decoded with too many bit errors: not visible).

    The image is the rendered image's green channel (the scene is grey: a white board, the
    black and white tag). The search is restricted to a region of interest around the
    corners of the previous frame (:func:`vsdrake.vision.apriltag.tag_roi`), and falls back
    to the whole image when the tag is not found there. The region is aligned to the
    detector's tiles; a tag then gets the corners it gets in the whole image to 1e-4 px in most
    frames, but AprilTag's coarse quad can differ and its refined corners with it (by up to
    0.11 px in 2 of 16 frames measured at 1280x960, 0.35-0.9 m). It costs 3.3 ms of CPU a
    frame instead of 8.0 ms for the whole image (decimate 2; measured under load). The region
    comes from the held detection of the last frame (the Context), so a sampled detector
    (``period_s``) uses it and an unsampled one searches every image whole. It hides a second
    tag of the same id *outside* the region (the rendered scene has one tag);
    ``roi_margin=None`` searches the whole image every frame.

    Parameters
    ----------
    family : str
        Tag family.
    tag_id : int
        The target's id.
    image_bounds : array_like, shape (2, 2)
        Image bounds in K's units.
    pixel_size : float
        K's units per pixel.
    settings : DetectorSettings, optional
        AprilTag settings (default: ``decimate`` 2, ``border_margin_px`` 4).
    roi_margin : float or None
        Margin of the region of interest around the previous corners, as a fraction of their
        bounding box's larger side (at least 32 px); None: no region.
    period_s : float or None
        Camera frame period [s] (see :class:`DiscDetector`).
    K : array_like, shape (3, 3), optional
        The camera's intrinsics in K's image units; needed with ``distortion``.
    distortion : array_like, shape (4,) or (5,), optional
        The image's lens ``[k1, k2, p1, p2(, k3)]``: the tag found in the raw image is
        detected again in an undistorted patch (the lens curves its straight edges;
        :func:`~vsdrake.vision.apriltag.observe_tag`), its corners still raw image
        coordinates.
    """

    def __init__(
        self,
        family: str,
        tag_id: int,
        image_bounds,
        pixel_size,
        *,
        settings: DetectorSettings | None = None,
        roi_margin: float | None = 0.5,
        period_s: float | None = None,
        K=None,
        distortion=None,
    ):
        self._family = str(family)
        self._tag_id = int(tag_id)
        self._settings = settings or DetectorSettings()
        self._roi_margin = None if roi_margin is None else float(roi_margin)
        self.roi_misses = 0  # diagnostics (outside the Context): region searches that missed
        self._lens = _opencv_lens(K, distortion, image_bounds, pixel_size)
        super().__init__(4, image_bounds, pixel_size, period_s)

    def observe(self, rgba: np.ndarray, previous_corners: np.ndarray | None = None):
        """The :class:`~vsdrake.vision.apriltag.TagObservation` of one image.

        Parameters
        ----------
        rgba : (H, W, 4) or (H, W) array
            The image, uint8.
        previous_corners : (4, 2) array, optional
            The last frame's corners in OpenCV's pixel convention: the region searched first.

        Returns
        -------
        vsdrake.vision.apriltag.TagObservation
            Corners in OpenCV's pixel convention.
        """
        gray = rgba[..., 1] if rgba.ndim == 3 else rgba
        if self._roi_margin is not None and previous_corners is not None:
            roi = tag_roi(previous_corners, gray.shape, self._roi_margin)
            obs = observe_tag(gray, self._family, self._tag_id, self._settings, *self._lens,
                              roi=roi)
            if obs.visible:
                return obs
            self.roi_misses += 1
        return observe_tag(gray, self._family, self._tag_id, self._settings, *self._lens)

    def detect(self, rgba: np.ndarray, previous: Detection | None = None):
        """Features (8,) in K's image coordinates and visibility (4,) of one image; the region
        of interest comes from ``previous`` (the held detection of the last frame)."""
        corners = None
        if previous is not None and previous.frame != NO_FRAME and previous.visible.all():
            uv = image_to_pixels(previous.features.reshape(4, 2), self._bounds, self._pixel)
            corners = uv - _OPENCV_TO_CORNER_ORIGIN
        obs = self.observe(rgba, corners)
        features = pixels_to_image(
            obs.corners + _OPENCV_TO_CORNER_ORIGIN, self._bounds, self._pixel
        )
        return features.ravel(), np.full(4, float(obs.visible))
