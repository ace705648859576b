"""BlazePose GHUM landmark models (Google, Apache-2.0): the weights registry's entries.

The three ``.tflite`` files MediaPipe's pose solution runs. MediaPipe's Python wheel ships only ``full``
(and only up to 0.10.21) and downloads the others on first use; all three are inside the npm package
``@mediapipe/pose`` 0.5.1675469404, whose files are the ones checksummed here (the wheel's ``full`` is
byte-identical). :mod:`.catalog` registers them with the ViTPose checkpoints.

``hipkin models download blazepose-heavy`` fetches MediaPipe's own published copy; ``--from npm`` packs
the npm package instead (what ``make install`` does, since only package registries are reachable on
some machines). Either is verified against the same checksum.
"""

from __future__ import annotations

from hipkin_core.weights import Weights

NPM_PACKAGE = "@mediapipe/pose@0.5.1675469404"
_ASSETS = "https://storage.googleapis.com/mediapipe-assets/"
# variant: (sha256, bytes) of the npm package's files
_FILES = {
    "lite": ("f17bfbecadb61c3be1baa8b8d851cc6619c870a87167b32848ad20db306b9d61", 2_819_824),
    "full": ("e9a5c5cb17f736fafd4c2ec1da3b3d331d6edbe8a0d32395855aeb2cdfd64b9f", 6_440_512),
    "heavy": ("59e42d71bcd44cbdbabc419f0ff76686595fd265419566bd4009ef703ea8e1fe", 27_709_200),
}


def _weights(variant: str) -> Weights:
    digest, size = _FILES[variant]
    file_name = f"pose_landmark_{variant}.tflite"
    return Weights(
        name=f"blazepose-{variant}",
        file_name=file_name,
        urls=(_ASSETS + file_name,),
        sha256=digest,
        size_bytes=size,
        npm=(NPM_PACKAGE, f"package/{file_name}"),
        layout="tflite",
        licence="Apache-2.0",
        stage="pose2d",
        used_by=f"blazepose-{variant}",
        description=(
            f"BlazePose GHUM {variant} landmark model (33 landmarks + alignment points, 256x256 input, TFLite); "
            f"also inside the npm package {NPM_PACKAGE} (`hipkin models download blazepose-{variant} --from npm`)"
        ),
        metadata={
            "keypoints": "blazepose33 (mapped to coco17 by joint name)",
            "input": "1x256x256x3 float32 RGB in [0, 1], a square region around the person",
            "training_data": "Google's in-house images fitted with GHUM (not COCO); no COCO AP published",
            "checksum_source": f"sha256 of the file inside the npm package {NPM_PACKAGE} (computed here)",
        },
    )


CATALOGUE: tuple[Weights, ...] = tuple(_weights(variant) for variant in _FILES)
