"""The pydantic schema of session sidecars (``<stem>.json``) and dataset manifests (``manifest.json``),
with the format names, versions and CSV column prefixes they use."""

from __future__ import annotations

from typing import Literal

import pydantic
from pydantic import BaseModel, ConfigDict, Field

from hipkin_core.containers import SensorPlacement, SessionMetadata
from hipkin_core.conventions import FRAME_CONVENTION

SESSION_FORMAT = "hipkin-session"
#: Version 2 adds the block checksums (``block_rows``, ``block_sha256``); version 1 files read as before.
SESSION_VERSION = 2
DATASET_FORMAT = "hipkin-dataset"
DATASET_VERSION = 1
MANIFEST_NAME = "manifest.json"

LABEL_PREFIX = "label_"
ANNOTATION_PREFIX = "ann_"
TIME_COLUMN = "time"

_NUMERIC_DTYPES = frozenset(
    {"float64", "float32", "float16", "int64", "int32", "int16", "int8", "uint64", "uint32", "uint16", "uint8"}
)
ANNOTATION_DTYPES = frozenset(_NUMERIC_DTYPES | {"bool", "str"})


class _Schema(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class ChannelSpec(_Schema):
    """One IMU channel of the CSV and its unit."""

    name: str
    unit: str


class LabelSpec(_Schema):
    """The angle label columns (``label_<column>`` in the CSV), all in degrees."""

    columns: tuple[str, ...]
    units: Literal["deg"] = "deg"
    definition: str = "unspecified"
    source: Literal["mocap", "vision", "simulated", "none"] = "none"
    warmup_runs: tuple[tuple[int, int], ...] = Field(
        default=(), description="[start, stop) row ranges flagged as estimator warm-up"
    )


class AnnotationSpec(_Schema):
    """One per-sample annotation column (``ann_<name>`` in the CSV)."""

    name: str
    dtype: str

    @pydantic.field_validator("dtype")
    @classmethod
    def _known_dtype(cls, dtype: str) -> str:
        if dtype not in ANNOTATION_DTYPES:
            raise ValueError(f"unknown annotation dtype {dtype!r}; expected one of {sorted(ANNOTATION_DTYPES)}")
        return dtype


class SessionSidecar(_Schema):
    """The JSON sidecar ``<stem>.json`` of a session CSV."""

    format: str = SESSION_FORMAT
    version: int = SESSION_VERSION
    metadata: SessionMetadata
    rate_hz: float = Field(gt=0)
    frame_convention: str = FRAME_CONVENTION
    channels: tuple[ChannelSpec, ...]
    placements: dict[str, SensorPlacement] = Field(default_factory=dict)
    labels: LabelSpec | None = None
    annotations: tuple[AnnotationSpec, ...] = ()
    rows: int | None = Field(default=None, ge=0, description="data rows in the CSV; null while being written")
    sha256: str | None = Field(default=None, description="sha256 of the CSV bytes; null while being written")
    complete: bool = Field(default=True, description="false while a SessionWriter is still writing")
    block_rows: int | None = Field(default=None, ge=1, description="data rows per checksummed block (version 2)")
    block_sha256: tuple[str, ...] = Field(
        default=(), description="sha256 of the bytes of each block of block_rows data rows, recorded as written"
    )
    last_block_cut_sha256: str | None = Field(
        default=None, description="sha256 of the last block without its last row (checks a file cut in its last line)"
    )

    @pydantic.model_validator(mode="after")
    def _blocks_need_a_size(self) -> SessionSidecar:
        if self.block_sha256 and self.block_rows is None:
            raise ValueError("block_sha256 is given without block_rows")
        digests = (*self.block_sha256, *([self.last_block_cut_sha256] if self.last_block_cut_sha256 else []))
        if any(len(d) != 64 or any(c not in "0123456789abcdef" for c in d) for d in digests):
            raise ValueError("block_sha256: expected 64 lower-case hex digits per block")
        return self

    def header(self) -> list[str]:
        columns = [TIME_COLUMN] + [c.name for c in self.channels]
        if self.labels is not None:
            columns += [LABEL_PREFIX + c for c in self.labels.columns]
        columns += [ANNOTATION_PREFIX + a.name for a in self.annotations]
        return columns


class ManifestEntry(_Schema):
    """One session of a dataset manifest."""

    session_id: str
    subject: str
    gait: str
    protocol: str
    label_source: str
    csv: str
    sidecar: str
    rows: int = Field(ge=0)
    sha256: str


class DatasetManifest(_Schema):
    """``manifest.json`` of a dataset folder."""

    format: str = DATASET_FORMAT
    version: int = DATASET_VERSION
    sessions: tuple[ManifestEntry, ...] = ()
