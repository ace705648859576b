"""Session files, datasets and OpenSim motion export.

A **session** is two files sharing a stem: ``<stem>.csv`` (one row per IMU sample) and ``<stem>.json``
(the sidecar: metadata, channels and units, placements, label and annotation columns, row count and
the CSV's sha256). See ``docs/formats.md`` for the full description and an example.

CSV layout::

    time,<imu channels...>,label_<angle>...,ann_<annotation>...

* numbers are written with ``repr`` (shortest round-trip form), so a written session reads back
  bit for bit; an empty label cell (or ``nan``) is NaN, i.e. no label;
* annotation cells follow their dtype (``float*``: number, empty = NaN; ``int*``; ``bool``:
  ``true``/``false``; ``str``: any text without line breaks, quoted by the csv module when needed).

Reading is strict: any malformed cell, column or count is a :class:`~hipkin_core.errors.ValidationError`
naming the file, line and column, what was found and what was expected. The one exception is a
truncated **last** line (no end of line: what a power cut or kill leaves), which is dropped with a
:class:`UserWarning`; the whole-file row count and sha256 are then not checkable, but every block of
rows whose checksum the sidecar records still is (a changed byte anywhere in them is an error). A
sidecar whose ``complete`` flag is false (a :class:`SessionWriter` that was never closed) is read the
same way, with a warning. A CSV without rows under a sidecar that promises rows is an error. Writers
take a lock file (:mod:`hipkin_core.locks`) and never leave new metadata over old rows.

A **dataset** is a folder of sessions plus ``manifest.json`` (:func:`write_dataset`,
:func:`read_dataset`, :class:`Dataset`).

:func:`write_mot` exports joint angles as an OpenSim ``.mot`` motion file.

The package keeps one job per module (each imports only modules above it in this list)::

    fileio       session path naming, atomic write + fsync (temporary siblings swept), JSON, OS errors
    blocks       the sha256 of every block of rows (complete rows stay verifiable in a cut file)
    schema       the pydantic sidecar and manifest models, format names, versions, column prefixes
    sidecar      sidecar content validation and read_sidecar
    cells        formatting and strict parsing of CSV cells and lines
    csv_session  write_session / read_session
    writer       SessionWriter
    datasets     Dataset, write_dataset, read_manifest, read_dataset
    opensim      write_mot / read_mot and the OpenSim model table
"""

from hipkin_core.sessions.csv_session import read_session, write_session
from hipkin_core.sessions.datasets import Dataset, dataset_target, read_dataset, read_manifest, write_dataset
from hipkin_core.sessions.fileio import PathLike, session_paths
from hipkin_core.sessions.opensim import (
    OPENSIM_COORDINATES,
    OPENSIM_MODELS,
    OpenSimModel,
    opensim_model,
    read_mot,
    write_mot,
)
from hipkin_core.sessions.schema import (
    ANNOTATION_DTYPES,
    ANNOTATION_PREFIX,
    DATASET_FORMAT,
    DATASET_VERSION,
    LABEL_PREFIX,
    MANIFEST_NAME,
    SESSION_FORMAT,
    SESSION_VERSION,
    TIME_COLUMN,
    AnnotationSpec,
    ChannelSpec,
    DatasetManifest,
    LabelSpec,
    ManifestEntry,
    SessionSidecar,
)
from hipkin_core.sessions.sidecar import read_sidecar
from hipkin_core.sessions.writer import SessionWriter

__all__ = [
    "ANNOTATION_DTYPES",
    "ANNOTATION_PREFIX",
    "LABEL_PREFIX",
    "PathLike",
    "TIME_COLUMN",
    "AnnotationSpec",
    "ChannelSpec",
    "DATASET_FORMAT",
    "DATASET_VERSION",
    "Dataset",
    "DatasetManifest",
    "LabelSpec",
    "MANIFEST_NAME",
    "ManifestEntry",
    "OPENSIM_COORDINATES",
    "OPENSIM_MODELS",
    "OpenSimModel",
    "SESSION_FORMAT",
    "SESSION_VERSION",
    "SessionSidecar",
    "SessionWriter",
    "dataset_target",
    "opensim_model",
    "read_dataset",
    "read_manifest",
    "read_mot",
    "read_session",
    "read_sidecar",
    "session_paths",
    "write_dataset",
    "write_mot",
    "write_session",
]
