"""Built-in 2D pose models: native ViTPose S/B/L/H (torch, ``vitpose-*``; ONNX Runtime, ``vitpose-*-onnx``),
BlazePose GHUM lite/full/heavy (``blazepose-*``, LiteRT), ``onnx-pose`` (any top-down heatmap or SimCC
ONNX model described by a TOML file) and the catalogue of their weights. The YOLO pose head
(``yolo-pose``, ``yolo-pose-onnx``) lives with the rest of the YOLO family in the ``detectors`` plugin,
so the two share one YOLO runtime without a plugin importing another.

This module only registers (lazy "module:Class" factories and the weights catalogue); nothing heavy is
imported when plugins are listed.
"""

from __future__ import annotations

from hipkin_core.hookspecs import hookimpl
from hipkin_plugins.pose2d.catalog import register_weights  # noqa: F401  (a hook of this plugin)

_BLAZEPOSE = {"lite": "2.8 MB", "full": "6.4 MB", "heavy": "27.7 MB, the most accurate"}
_SIZES = {"small": "24.3 M", "base": "90.0 M", "large": "308.5 M", "huge": "637.2 M"}  # parameters
#: (name suffix, module, class suffix, summary, requires, install)
_BACKENDS = (
    (
        "",
        "vitpose",
        "",
        "COCO-17 keypoints from ViTPose-{S} ({parameters} parameters), native torch, on box crops; mmpose 1.x or "
        "ViTPose-repository checkpoints",
        ["torch", "cv2"],
        "pip install 'hipkin[vision]'",
    ),
    (
        "-onnx",
        "vitpose_onnx",
        "Onnx",
        "vitpose-{size} on an ONNX export (fp32 or dynamic int8): onnxruntime + numpy + cv2 only",
        ["onnxruntime", "cv2"],
        "pip install 'hipkin[runtime,video]' (exporting a checkpoint needs 'hipkin[vision]')",
    ),
)


@hookimpl
def register_stages(register) -> None:
    for size, parameters in _SIZES.items():
        for suffix, module, class_suffix, summary, requires, install in _BACKENDS:
            register(
                "pose2d",
                f"vitpose-{size}{suffix}",
                f"hipkin_plugins.pose2d.{module}:VitPose{size.capitalize()}{class_suffix}",
                summary=summary.format(S=size[0].upper(), size=size, parameters=parameters),
                consumes="video|track",
                produces="coco17",
                weights=[f"vitpose-{size}-mmpose", f"vitpose-{size}-original"],
                licence="Apache-2.0",
                requires=requires,
                install=install,
            )
    for variant, summary in _BLAZEPOSE.items():
        register(
            "pose2d",
            f"blazepose-{variant}",
            f"hipkin_plugins.pose2d.blazepose_tflite:BlazePose{variant.capitalize()}",
            summary=f"COCO-17 keypoints from Google's BlazePose GHUM {variant} landmark model ({summary}) on box "
            "regions refined as MediaPipe does; LiteRT (ai-edge-litert) + numpy + cv2, no MediaPipe",
            consumes="video|track",
            produces="coco17",
            weights=[f"blazepose-{variant}"],
            licence="Apache-2.0",
            requires=["ai_edge_litert", "cv2"],
            install="pip install 'hipkin[blazepose]'; weights: make blazepose-weights",
        )
    register(
        "pose2d",
        "onnx-pose",
        "hipkin_plugins.pose2d.onnx_pose:OnnxPose",
        summary="any top-down heatmap or SimCC pose model exported to ONNX, described by a TOML file (config=); "
        "onnxruntime + numpy + cv2 only",
        consumes="video|track",
        produces="keypoints2d",  # the layout is the TOML's
        licence="Apache-2.0",  # the code; a model file keeps its own licence
        requires=["onnxruntime", "cv2"],
        install="pip install 'hipkin[runtime,video]'",
    )
