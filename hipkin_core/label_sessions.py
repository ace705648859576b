"""Vision labels → a training session: angles from a video on the IMU clock, ready for ``hipkin adapt``.

:func:`labels_to_session` takes what a labelling run made (:class:`~hipkin_core.labelling.VideoLabels`,
or bare :class:`~hipkin_core.containers.JointAngles` with an optional
:class:`~hipkin_core.label_confidence.LabelConfidence`) and an IMU session or recording, and returns a
:class:`~hipkin_core.containers.Session` whose labels are the vision angles

* with the low-confidence samples masked (NaN; rule in :mod:`hipkin_core.label_confidence`),
* shifted by ``offset_s`` (video clock → IMU clock) and resampled onto the IMU time stamps by
  :func:`~hipkin_core.resample.align_labels` (linear; gaps and the time outside the video stay NaN).

What is recorded, all in fields the session format already has (so old readers read it unchanged):

* ``metadata.label_source = "vision"``;
* ``metadata.extra["vision_labels"]``: the labelling provenance (the chain's stages, video, tracking —
  :attr:`VideoLabels.provenance`, or ``provenance`` given), the offset, the video and IMU time ranges
  and their overlap (IMU clock), labelled and masked sample counts, and the confidence rule and
  summary (:meth:`LabelConfidence.summary`; ``None`` without a confidence);
* per-sample annotation columns (CSV ``ann_…``): ``label_confidence_<angle>`` (float, the confidence
  at the IMU sample: the lower of the two video frames around it, 0 outside the video) and
  ``label_masked_<angle>`` (bool, True where a label existed but was masked for low confidence).

Checks: the IMU session and the shifted video must overlap (else a
:class:`~hipkin_core.errors.ValidationError` giving both time ranges and the offset); an overlap shorter
than ``min_overlap_s`` (default 2.5 s, about two gait cycles) gives a :class:`ShortOverlapWarning`,
since adaptation needs whole labelled cycles; a video or IMU rate outside :data:`PLAUSIBLE_VIDEO_HZ` /
:data:`PLAUSIBLE_IMU_HZ` is an error (it is usually a time stamp in the wrong unit).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from hipkin_core.containers import ImuRecording, JointAngles, Session, SessionMetadata
from hipkin_core.errors import ValidationError
from hipkin_core.label_confidence import ConfidenceRule, LabelConfidence, video_label_confidence
from hipkin_core.resample import align_labels

PLAUSIBLE_VIDEO_HZ: tuple[float, float] = (5.0, 1000.0)
"""Label (video frame) rates accepted, Hz."""
PLAUSIBLE_IMU_HZ: tuple[float, float] = (10.0, 5000.0)
"""IMU sample rates accepted, Hz."""
DEFAULT_MIN_OVERLAP_S = 2.5
"""About two gait cycles (a stride takes ~1–1.3 s at walking speeds)."""
CONFIDENCE_PREFIX = "label_confidence_"
MASKED_PREFIX = "label_masked_"


class ShortOverlapWarning(UserWarning):
    """The video covers too little of the IMU session for the 1–2 whole gait cycles adaptation needs."""


def labels_to_session(
    labels: Any,
    imu: Session | ImuRecording,
    *,
    offset_s: float = 0.0,
    confidence: LabelConfidence | None = None,
    rule: ConfidenceRule | None = None,
    extractor: Any = None,
    metadata: SessionMetadata | None = None,
    provenance: Mapping[str, Any] | None = None,
    max_gap_s: float | None = None,
    min_overlap_s: float = DEFAULT_MIN_OVERLAP_S,
) -> Session:
    """A training session whose labels are the vision angles on ``imu``'s clock (module docstring).

    ``labels``: VideoLabels (its filtered ``angles``; the confidence is computed from its keypoints and
    track with ``rule`` and ``extractor``'s declared joints unless ``confidence`` is given) or
    JointAngles (``confidence`` optional: without one nothing is masked and no confidence recorded).
    ``imu``: a Session (its labels are replaced, its annotations kept) or an ImuRecording
    (``metadata`` then required). ``offset_s`` is added to the video times (video clock → IMU clock).
    ``max_gap_s``: see :func:`~hipkin_core.resample.resample_angles`."""
    angles, confidence, recorded = _unpack(labels, confidence, rule, extractor, provenance)
    recording = imu.imu if isinstance(imu, Session) else imu
    if not isinstance(recording, ImuRecording):
        raise ValidationError(f"labels_to_session.imu: expected a Session or ImuRecording, found {type(imu).__name__}")
    base = metadata or (imu.metadata if isinstance(imu, Session) else None)
    if base is None:
        raise ValidationError("labels_to_session: metadata is required when given an ImuRecording")
    offset = float(offset_s)
    if not np.isfinite(offset):
        raise ValidationError(f"labels_to_session.offset_s: expected a finite number of seconds, found {offset_s!r}")
    _check_rate("video labels", angles.times, PLAUSIBLE_VIDEO_HZ)
    _check_rate(f"IMU session {base.session_id!r}", recording.times, PLAUSIBLE_IMU_HZ)
    overlap = _overlap(angles.times + offset, recording.times, offset, base.session_id, min_overlap_s)

    trusted = angles if confidence is None else confidence.apply(angles)
    full = align_labels(recording, angles, metadata=base, offset_s=offset, max_gap_s=max_gap_s).labels
    session = align_labels(recording, trusted, metadata=base, offset_s=offset, max_gap_s=max_gap_s)
    assert session.labels is not None and full is not None  # align_labels always sets labels
    annotations = dict(imu.annotations) if isinstance(imu, Session) else {}
    masked_count = 0
    if confidence is not None:
        at_imu = confidence.at(recording.times, offset_s=offset)
        for k, name in enumerate(angles.columns):
            masked = np.isfinite(full.values[:, k]) & ~np.isfinite(session.labels.values[:, k])
            masked_count += int(masked.sum())
            for key, column in (
                (CONFIDENCE_PREFIX + name, at_imu[:, confidence.columns.index(name)]),
                (MASKED_PREFIX + name, masked),
            ):
                if key in annotations:
                    raise ValidationError(
                        f"labels_to_session: session {base.session_id!r} already has an annotation {key!r}; "
                        "label it from its unlabelled IMU recording instead"
                    )
                annotations[key] = column
    record = {
        **recorded,
        "offset_s": offset,
        "video_range_s": [float(angles.times[0]), float(angles.times[-1])],
        "imu_range_s": [float(recording.times[0]), float(recording.times[-1])],
        "overlap_s": [overlap[0], overlap[1]],
        "labelled_samples": int(np.isfinite(session.labels.values).any(axis=1).sum()),
        "masked_samples": masked_count,
        "confidence": None if confidence is None else confidence.summary(),
        "confidence_columns": None if confidence is None else [CONFIDENCE_PREFIX, MASKED_PREFIX],
    }
    labelled = base.model_copy(update={"label_source": "vision", "extra": {**base.extra, "vision_labels": record}})
    return Session(imu=recording, metadata=labelled, labels=session.labels, annotations=annotations)


def _unpack(
    labels: Any,
    confidence: LabelConfidence | None,
    rule: ConfidenceRule | None,
    extractor: Any,
    provenance: Mapping[str, Any] | None,
) -> tuple[JointAngles, LabelConfidence | None, dict[str, Any]]:
    if isinstance(labels, JointAngles):
        return labels, confidence, dict(provenance or {})
    if isinstance(getattr(labels, "angles", None), JointAngles) and hasattr(labels, "track"):
        if confidence is None:
            confidence = video_label_confidence(labels, extractor=extractor, rule=rule)
        return labels.angles, confidence, {**dict(getattr(labels, "provenance", {}) or {}), **dict(provenance or {})}
    raise ValidationError(
        f"labels_to_session.labels: expected VideoLabels or JointAngles, found {type(labels).__name__}"
    )


def _check_rate(what: str, times: np.ndarray, plausible: tuple[float, float]) -> float:
    if len(times) < 2:
        raise ValidationError(f"{what}: {len(times)} sample(s); expected at least two to label with")
    rate = 1.0 / float(np.median(np.diff(times)))
    low, high = plausible
    if not low <= rate <= high:
        raise ValidationError(
            f"{what}: a median sample rate of {rate:.4g} Hz over {times[0]:.4g}–{times[-1]:.4g} s; expected "
            f"{low:g}–{high:g} Hz (are the time stamps in seconds?)"
        )
    return rate


def _overlap(
    video: np.ndarray, imu: np.ndarray, offset: float, session_id: str, min_overlap_s: float
) -> tuple[float, float]:
    start, stop = max(float(video[0]), float(imu[0])), min(float(video[-1]), float(imu[-1]))
    ranges = (
        f"the video covers {video[0]:.3f}–{video[-1]:.3f} s on the IMU clock (offset {offset:+.3f} s added to "
        f"its {video[0] - offset:.3f}–{video[-1] - offset:.3f} s), the IMU session {session_id!r} "
        f"{imu[0]:.3f}–{imu[-1]:.3f} s"
    )
    if stop <= start:
        raise ValidationError(f"the IMU session does not overlap the video: {ranges}; check --offset")
    if stop - start < min_overlap_s:
        warnings.warn(
            f"the video overlaps the IMU session by only {stop - start:.2f} s ({ranges}); adaptation needs whole "
            f"gait cycles, about {min_overlap_s:g} s for two",
            ShortOverlapWarning,
            stacklevel=3,
        )
    return start, stop


__all__ = [
    "CONFIDENCE_PREFIX",
    "DEFAULT_MIN_OVERLAP_S",
    "MASKED_PREFIX",
    "PLAUSIBLE_IMU_HZ",
    "PLAUSIBLE_VIDEO_HZ",
    "ShortOverlapWarning",
    "labels_to_session",
]
