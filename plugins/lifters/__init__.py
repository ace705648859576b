"""Built-in 2D-to-3D lifters: VideoPose3D in native torch (``videopose3d``) and on an ONNX export
(``videopose3d-onnx``), with the official, mmpose and hipkin's simulated-data checkpoints.

This module only registers (lazy "module:Class" factories and the weights catalogue); nothing
heavy is imported when plugins are listed.
"""

from __future__ import annotations

from hipkin_core.hookspecs import hookimpl
from hipkin_plugins.lifters.catalog import CATALOGUE, register_weights  # noqa: F401  (a hook of this plugin)

LIFTER_WEIGHTS = [w.name for w in CATALOGUE]


@hookimpl
def register_stages(register) -> None:
    register(
        "lifter",
        "videopose3d",
        "hipkin_plugins.lifters.videopose3d:VideoPose3D",
        summary=(
            "VideoPose3D temporal convolutions (27/81/243 frames; official and mmpose checkpoints): 2D keypoints → "
            "h36m17, metres, root-relative; default: the official COCO model if cached, else the shipped sim-trained "
            "one"
        ),
        consumes="keypoints2d",
        produces="h36m17",
        weights=LIFTER_WEIGHTS,
        licence="Apache-2.0 (code); weights: CC BY-NC 4.0 (official), Apache-2.0 (mmpose), CC BY-SA 4.0 (sim)",
        requires=["torch"],
        install="pip install 'hipkin[vision]'",
    )
    register(
        "lifter",
        "videopose3d-onnx",
        "hipkin_plugins.lifters.videopose3d_onnx:VideoPose3DOnnx",
        summary="videopose3d on an ONNX export verified against torch: onnxruntime + numpy only at run time",
        consumes="keypoints2d",
        produces="h36m17",
        weights=LIFTER_WEIGHTS,
        licence="Apache-2.0 (code); weights as videopose3d",
        requires=["onnxruntime"],
        install="pip install 'hipkin[runtime]' (exporting a checkpoint needs 'hipkin[vision]')",
    )
