"""The TCN at run time: an ONNX export folder run with numpy + onnxruntime only (no torch, ever).

Make the folder with ``hipkin export MODEL --out DIR`` (or ``TcnEstimator.export_onnx(DIR)``) from a
trained ``tcn`` model, then::

    model = TcnOnnxEstimator(path=DIR)     # or TcnOnnxEstimator.load(DIR)
    angles = model.predict(recording)      # one pass of the windowed model over the whole recording
    model.reset()                          # builds the streaming session; do it before the control loop
    for sample in source.samples():
        estimate = model.step(sample.values)   # one new estimate per new sample

``predict`` and ``reset()`` + ``step`` give the same numbers as the torch ``TcnEstimator`` (±1e-4 deg,
checked at export time and recorded in ``model.json``), warm-up included: a reset is the zero history
that the windowed model pads with.

Streaming uses ``tcn_step_ring.onnx``: every convolution's history lives in numpy ring buffers laid
out (one row per phase of its dilation) so that the taps it reads and the slot it writes are
contiguous slices; those slices are bound once per ring position with onnxruntime IOBinding, so one
``step`` is one ``run_with_iobinding`` call on pre-bound buffers that moves no state (no copy but the
sample in and the estimate out; the returned float64 estimate is the only per-step Python allocation).
Sessions are single-threaded, sequential, with all graph optimisations. :meth:`get_state` and
:meth:`set_state` exchange the portable packed state (1, S) of ``tcn_step.onnx``, whichever graph runs.
An estimator instance is not thread-safe: stream from one thread.
"""

from __future__ import annotations

import json
import math
import shutil
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort

from hipkin_core.containers import ImuRecording, JointAngles, Session
from hipkin_core.errors import HipkinError, ValidationError
from hipkin_core.stages import Estimator
from hipkin_plugins.estimators.onnx_format import FORMAT, FORMAT_VERSION, METADATA_FILE, sha256_file

#: Steps between two re-alignments of the ring buffers (rounded up to a multiple of every dilation).
RING_PERIOD = 256


class InferenceOnlyError(HipkinError, NotImplementedError):
    """The estimator runs a fixed, exported model; it cannot be trained."""


# ------------------------------------------------------------------------------------------- files


def export_folder(path: str | Path) -> Path:
    """The export folder that ``path`` names: the folder itself or its ``model.json``."""
    path = Path(path)
    return path.parent if path.name == METADATA_FILE and path.is_file() else path


def read_metadata(path: str | Path, *, check_files: bool = True) -> tuple[Path, dict[str, Any]]:
    """Read and check ``model.json`` of an export folder (and, by default, the SHA-256 of its files)."""
    folder = export_folder(path)
    meta_path = folder / METADATA_FILE
    if not meta_path.is_file():
        raise ValidationError(f"{path}: not a hipkin TCN ONNX export (no {METADATA_FILE} in {folder})")
    try:
        metadata = json.loads(meta_path.read_text())
    except (OSError, ValueError) as exc:
        raise ValidationError(f"{meta_path}: unreadable ({type(exc).__name__}: {exc})") from None
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT:
        found = metadata.get("format") if isinstance(metadata, dict) else type(metadata).__name__
        raise ValidationError(f"{meta_path}: format {found!r}, expected {FORMAT!r}")
    if metadata.get("format_version") != FORMAT_VERSION:
        raise ValidationError(
            f"{meta_path}: {FORMAT} v{metadata.get('format_version')}, this hipkin reads v{FORMAT_VERSION}"
        )
    missing = [
        key
        for key in (
            "channels",
            "units",
            "outputs",
            "rate_hz",
            "receptive_field",
            "frame_convention",
            "files",
            "sha256",
            "state",
        )
        if key not in metadata
    ]
    if missing:
        raise ValidationError(f"{meta_path}: damaged, lacks {missing}")
    kinds = {"channels": list, "units": list, "outputs": list, "files": dict, "sha256": dict, "state": dict}
    wrong = [key for key, kind in kinds.items() if not isinstance(metadata[key], kind)]
    wrong += [key for key in ("rate_hz", "receptive_field") if not isinstance(metadata[key], (int, float))]
    if wrong or not all(isinstance(name, str) for name in metadata["files"].values()):
        raise ValidationError(f"{meta_path}: damaged, wrong types of {wrong or ['files']}")
    if "size" not in metadata["state"] or len(metadata["units"]) != len(metadata["channels"]):
        raise ValidationError(f"{meta_path}: damaged, state without size or units not one per channel")
    verification = metadata.get("verification")
    if isinstance(verification, dict) and verification.get("passed") is False:
        raise ValidationError(
            f"{folder}: this export failed its verification against torch (max |diff| "
            f"{verification.get('max_abs_diff_deg')} deg > {verification.get('tolerance_deg')} deg); re-export it"
        )
    if check_files:
        for name in metadata["files"].values():
            file = folder / name
            if not file.is_file():
                raise ValidationError(f"{folder}: the export lacks {name}")
            expected = metadata["sha256"].get(name)
            if expected != sha256_file(file):
                raise ValidationError(f"{file}: SHA-256 does not match {METADATA_FILE} (file changed or damaged)")
    return folder, metadata


def session_options() -> ort.SessionOptions:
    """One thread, sequential execution, every graph optimisation: the cheapest per-call setup."""
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.log_severity_level = 3
    return options


def open_session(path: str | Path, inputs: dict[str, list] | None = None) -> ort.InferenceSession:
    """An onnxruntime session of ``path``; with ``inputs`` (name → shape, ``model.json``'s), a graph whose
    inputs differ (another name, rank or fixed size) is refused naming both shapes."""
    try:
        session = ort.InferenceSession(str(path), sess_options=session_options(), providers=["CPUExecutionProvider"])
    except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own types for damaged graphs
        text = str(exc).strip().splitlines()
        raise ValidationError(
            f"{path}: not a loadable ONNX graph ({type(exc).__name__}: {text[0] if text else ''})"
        ) from None
    if inputs:
        found = {i.name: list(i.shape) for i in session.get_inputs()}
        for name, shape in inputs.items():
            have = found.get(name)
            fixed = [(a, b) for a, b in zip(have or [], shape) if isinstance(a, int) and isinstance(b, int)]
            if have is None or len(have) != len(shape) or any(a != b for a, b in fixed):
                raise ValidationError(
                    f"{path}: the graph's input {name!r} has shape {have}, expected {shape} as {METADATA_FILE} says "
                    f"(inputs: {found})"
                )
    return session


def _shared(array: np.ndarray) -> ort.OrtValue:
    """An OrtValue over ``array``'s own memory (onnxruntime does not copy CPU numpy arrays)."""
    value = ort.OrtValue.ortvalue_from_numpy(array)
    if value.data_ptr() != array.ctypes.data:  # pragma: no cover - guards the zero-copy assumption
        raise RuntimeError("onnxruntime copied a bound buffer; streaming state would be lost")
    return value


# ------------------------------------------------------------------------------------- step runners


class _Runner(ABC):
    """One streaming session: ``step(values)`` → float64 estimate; state in the packed layout."""

    def __init__(self, metadata: dict[str, Any]):
        self.n_inputs, self.n_outputs = len(metadata["channels"]), len(metadata["outputs"])
        state = metadata["state"]
        self.state_shape = (1, int(state["size"]))
        self.rows, self.width = int(state["rows"]), int(state["width"])
        self.segments = state["segments"]
        self.x = np.zeros((1, self.n_inputs), np.float32)
        self.y = np.zeros((1, self.n_outputs), np.float32)
        self._x, self._y = self.x[0], self.y[0]
        self._shape = (self.n_inputs,)

    def step(self, values: np.ndarray) -> np.ndarray:
        if type(values) is not np.ndarray:
            values = np.asarray(values, dtype=np.float64)
        if values.shape != self._shape:
            raise ValidationError(
                f"TcnOnnxEstimator.step: expected {self.n_inputs} values in the order of "
                f"input_channels, found shape {values.shape}"
            )
        x = self._x
        x[...] = values
        if not math.isfinite(x.dot(x)):  # NaN/inf (or |x| > 1e19) anywhere; the state is left untouched
            self._reject(values)
        self.advance()
        return self._y.astype(np.float64)

    def _reject(self, values: np.ndarray) -> None:
        if np.isfinite(self._x).all():
            raise ValidationError(f"TcnOnnxEstimator.step: values too large for float32 inference: {values}")
        raise ValidationError(f"TcnOnnxEstimator.step: expected finite values, found {values}")

    @abstractmethod
    def advance(self) -> None:
        """Run one step on the sample already in ``self.x`` (float32, unchecked)."""

    @abstractmethod
    def reset(self) -> None:
        """Zero state: the zero history that batch padding supplies."""

    @abstractmethod
    def get_state(self) -> np.ndarray:
        """The state in the packed (1, S) layout of tcn_step.onnx."""

    @abstractmethod
    def set_state(self, state: np.ndarray) -> None:
        """Restore a state in the packed layout."""

    def _packed(self, state: Any) -> np.ndarray:
        array = np.asarray(state)
        if array.size != self.state_shape[1] or array.ndim not in (1, 2) or (array.ndim == 2 and array.shape[0] != 1):
            raise ValidationError(
                f"TcnOnnxEstimator.set_state: expected a state of shape {self.state_shape}, found {array.shape}"
            )
        array = np.asarray(array, dtype=np.float32).reshape(self.state_shape)
        if not np.isfinite(array).all():
            raise ValidationError("TcnOnnxEstimator.set_state: the state holds NaN or infinite values")
        return array


class PackedRunner(_Runner):
    """``tcn_step.onnx``: (x, state) → (y, state_out), ping-pong between two pre-bound state buffers."""

    def __init__(self, session: ort.InferenceSession, metadata: dict[str, Any]):
        super().__init__(metadata)
        self._states = [np.zeros(self.state_shape, np.float32) for _ in range(2)]
        x_value, y_value = _shared(self.x), _shared(self.y)
        state_values = [_shared(s) for s in self._states]
        bindings = []
        for side in (0, 1):
            binding = session.io_binding()
            binding.bind_ortvalue_input("x", x_value)
            binding.bind_ortvalue_input("state", state_values[side])
            binding.bind_ortvalue_output("y", y_value)
            binding.bind_ortvalue_output("state_out", state_values[1 - side])
            bindings.append(binding)
        self._keep = (session, bindings, x_value, y_value, state_values)
        self._run, self._bindings = session.run_with_iobinding, bindings
        self._side = 0

    def advance(self) -> None:
        self._run(self._bindings[self._side], None)
        self._side ^= 1

    def reset(self) -> None:
        self._states[self._side].fill(0.0)

    def get_state(self) -> np.ndarray:
        return self._states[self._side].copy()

    def set_state(self, state: np.ndarray) -> None:
        self._states[self._side][...] = self._packed(state)


class RingRunner(_Runner):
    """``tcn_step_ring.onnx`` with numpy ring buffers that need no copying.

    Convolution ``i`` with dilation ``d`` and ``k − 1`` past taps keeps a buffer (d, k − 1 + P/d, width):
    row ``p`` collects the inputs of the steps ``≡ p (mod d)``, so its taps at step ``t`` — ``t − d, …,
    t − (k−1)·d`` — are the ``k − 1`` slots before the one that the step writes. ``P`` (``RING_PERIOD``
    rounded up to a multiple of every dilation) bindings, one per ring position, are made once; after
    ``P`` steps each phase's last ``k − 1`` slots move to its front (a few small numpy copies)."""

    def __init__(self, session: ort.InferenceSession, metadata: dict[str, Any], period: int = RING_PERIOD):
        super().__init__(metadata)
        ring = metadata["ring"]
        convs = [(int(i), self.segments[int(i)]) for i in ring["convolutions"]]
        if convs:
            step = math.lcm(*(seg["dilation"] for _, seg in convs))
            self.period = step * max(1, -(-int(period) // step))
        else:  # nothing to remember (kernel_size 1)
            self.period = 1
        self._convs = []  # (buffer, dilation, taps, history, first packed row)
        for _, seg in convs:
            d, taps = int(seg["dilation"]), int(seg["kernel_size"]) - 1
            buffer = np.zeros((d, taps + self.period // d, self.width), np.float32)
            self._convs.append((buffer, d, taps, int(seg["rows"]), int(seg["row"])))
        x_value, y_value = _shared(self.x), _shared(self.y)
        values: list[ort.OrtValue] = [x_value, y_value]
        bindings = []
        for t in range(self.period):
            binding = session.io_binding()
            binding.bind_ortvalue_input("x", x_value)
            binding.bind_ortvalue_output("y", y_value)
            for (i, _), (buffer, d, taps, _, _) in zip(convs, self._convs):
                phase, slot = t % d, taps + t // d
                past = _shared(buffer[phase, slot - taps : slot].reshape(1, -1))
                now = _shared(buffer[phase, slot].reshape(1, -1))
                binding.bind_ortvalue_input(f"past_{i}", past)
                binding.bind_ortvalue_output(f"in_{i}", now)
                values += [past, now]
            bindings.append(binding)
        self._keep = (session, bindings, values)
        self._run, self._bindings = session.run_with_iobinding, bindings
        self._wrap = [(buffer, taps) for buffer, _, taps, _, _ in self._convs]
        self._t = 0

    def advance(self) -> None:
        t = self._t
        self._run(self._bindings[t], None)
        t += 1
        if t == self.period:
            t = 0
            for buffer, taps in self._wrap:
                buffer[:, :taps] = buffer[:, -taps:]
        self._t = t

    def reset(self) -> None:
        for buffer, *_ in self._convs:
            buffer.fill(0.0)
        self._t = 0

    def _where(self, history: int, d: int, taps: int) -> tuple[np.ndarray, np.ndarray]:
        """(phase, slot) of the inputs at t − history … t − 1 (packed-segment order) before step ``t``."""
        steps = self._t - (history - np.arange(history))
        return steps % d, taps + steps // d

    def get_state(self) -> np.ndarray:
        packed = np.zeros((self.rows, self.width), np.float32)
        for buffer, d, taps, history, row in self._convs:
            phase, slot = self._where(history, d, taps)
            packed[row : row + history] = buffer[phase, slot]
        return packed.reshape(self.state_shape) if self.rows else np.zeros(self.state_shape, np.float32)

    def set_state(self, state: np.ndarray) -> None:
        packed = self._packed(state)
        self.reset()
        if not self.rows:
            return
        packed = packed.reshape(self.rows, self.width)
        for buffer, d, taps, history, row in self._convs:
            phase, slot = self._where(history, d, taps)
            buffer[phase, slot] = packed[row : row + history]


# ---------------------------------------------------------------------------------------- estimator


class TcnOnnxEstimator(Estimator):
    """A trained TCN exported to ONNX, run with onnxruntime: inference only (train with ``tcn``, then
    ``hipkin export``). ``path``: the export folder (or its ``model.json``)."""

    inference_only = True
    model_format = FORMAT
    model_format_version = FORMAT_VERSION

    def __init__(self, path: str | Path):
        self._folder, self._meta = read_metadata(path)
        self._folder = self._folder.resolve()
        meta = self._meta
        self._channels = tuple(str(c) for c in meta["channels"])
        self._outputs = tuple(str(c) for c in meta["outputs"])
        self._units = tuple(meta["units"])
        self._rate_hz = float(meta["rate_hz"])
        self._receptive_field = int(meta["receptive_field"])
        self.frame_convention_ = str(meta["frame_convention"])
        self._windowed: ort.InferenceSession | None = None
        self._runner: _Runner | None = None

    # ------------------------------------------------------------------ description
    def get_params(self) -> dict[str, Any]:
        return {"path": str(self._folder)}

    @property
    def path(self) -> Path:
        return self._folder

    @property
    def input_channels(self) -> tuple[str, ...]:
        return self._channels

    @property
    def output_names(self) -> tuple[str, ...]:
        return self._outputs

    @property
    def rate_hz(self) -> float:
        return self._rate_hz

    @property
    def receptive_field(self) -> int:
        return self._receptive_field

    @property
    def units_(self) -> tuple[str | None, ...]:
        return self._units

    @property
    def metadata(self) -> dict[str, Any]:
        """A copy of ``model.json``."""
        return json.loads(json.dumps(self._meta))

    @property
    def model_card(self) -> dict[str, str]:
        return dict(self._meta.get("model_card", {}))

    @property
    def input_units(self) -> tuple[str, ...]:
        return tuple(str(u) for u in self._units)

    @property
    def frame_convention(self) -> str:
        return self.frame_convention_

    @property
    def provenance(self) -> dict[str, Any]:
        """The provenance of the TCN this was exported from."""
        return dict(self._meta.get("provenance") or {})

    @property
    def full_scale(self) -> dict[str, Any]:
        return dict(self._meta.get("full_scale") or {})

    @property
    def state_shape(self) -> tuple[int, int]:
        return (1, int(self._meta["state"]["size"]))

    # ------------------------------------------------------------------ training
    def fit(self, sessions: Sequence[Session]) -> TcnOnnxEstimator:
        raise InferenceOnlyError(
            "TcnOnnxEstimator runs an exported model and cannot be trained: train the 'tcn' estimator "
            "(hipkin train DATA --out model.pt), then export it (hipkin export model.pt --out DIR)"
        )

    # ------------------------------------------------------------------ inference
    def predict(self, recording: ImuRecording) -> JointAngles:
        self.check_compatible(recording)
        self.check_timeline(recording, "predict")
        x = np.ascontiguousarray(recording.select(self._channels).values.T, dtype=np.float32)[None]
        if x.shape[2] == 0:
            values = np.zeros((0, len(self._outputs)))
        else:
            if self._windowed is None:
                windowed = self._meta.get("windowed") or {}
                self._windowed = open_session(self._folder / self._meta["files"]["windowed"], windowed.get("inputs"))
            values = self._windowed.run(["y"], {"x": x})[0][0].T.astype(np.float64)
        return self._angles(values, recording, definition="tcn")

    def _streaming(self) -> _Runner:
        if self._runner is None:
            files = self._meta["files"]
            if "step_ring" in files and "ring" in self._meta:
                ring_inputs = {"x": [1, len(self._channels)]}
                self._runner = RingRunner(open_session(self._folder / files["step_ring"], ring_inputs), self._meta)
            else:
                self._runner = self.packed_runner()
        return self._runner

    def packed_runner(self) -> PackedRunner:
        """A separate streaming session on the portable packed-state graph (``tcn_step.onnx``)."""
        step = self._meta.get("step") or {}
        return PackedRunner(open_session(self._folder / self._meta["files"]["step"], step.get("inputs")), self._meta)

    def reset(self) -> None:
        """Forget the history (zero state). Also builds the streaming session on first use, so call it
        before a real-time loop."""
        self._streaming().reset()

    def step(self, values: np.ndarray) -> np.ndarray:
        """One sample (C,) of ``input_channels`` → the newest estimate (float64); the base class adds
        ``time=`` and the input guard (impossible values refused with the state untouched, gaps reset
        the history: see :class:`~hipkin_core.stages.Estimator`)."""
        return (self._runner or self._streaming()).step(values)

    def get_state(self) -> np.ndarray:
        """The streaming history as the packed state (1, S) float32 of ``tcn_step.onnx`` (a copy)."""
        return self._streaming().get_state()

    def set_state(self, state: np.ndarray) -> None:
        """Continue streaming from a state returned by :meth:`get_state` (shape (1, S) or (S,))."""
        self._streaming().set_state(state)

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | Path) -> None:
        """Copy the export folder (its listed files only) to the folder ``path``."""
        target = Path(path)
        if target.exists() and not target.is_dir():
            raise ValidationError(f"{target}: exists and is not a folder; an ONNX export is a folder")
        if target.exists() and target.resolve() == self._folder:
            return
        target.mkdir(parents=True, exist_ok=True)
        for name in (*self._meta["files"].values(), METADATA_FILE):
            shutil.copyfile(self._folder / name, target / name)

    @classmethod
    def load(cls, path: str | Path) -> TcnOnnxEstimator:
        return cls(path)

    @classmethod
    def can_load(cls, path: str | Path) -> bool:
        try:
            read_metadata(path, check_files=False)
        except Exception:  # noqa: BLE001 - can_load never raises: a damaged or foreign file is not ours
            return False
        return True


__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "InferenceOnlyError",
    "PackedRunner",
    "RingRunner",
    "TcnOnnxEstimator",
    "open_session",
    "read_metadata",
    "session_options",
    "sha256_file",
]
