"""The published checkpoints this plugin's stages load (the weights registry's entries).

VideoPose3D's official checkpoints (facebookresearch/VideoPose3D, CC BY-NC 4.0) and mmpose's
VideoPose3D port. All are the 243-frame temporal convolution (filter widths 3,3,3,3,3, 1024
channels, 17 joints in, 17 Human3.6M joints out, camera space, root-relative). Each declares the 2D
layout it was trained on, which a lifter must feed it (``input_layout`` in the metadata):

- ``pretrained_h36m_detectron_coco.bin`` expects **COCO-17** keypoints (Detectron's keypoint R-CNN);
  the COCO-to-Human3.6M mapping is learned, not a conversion step (INFERENCE.md).
- ``pretrained_h36m_cpn.bin`` and the mmpose files expect **Human3.6M-ordered** 2D keypoints (CPN
  detections fine-tuned on Human3.6M, or ground truth).

- ``videopose3d-sim`` is hipkin's own: the same architecture (243 frames, 64 channels) trained on the
  simulator's COCO-17 2D / Human3.6M-17 3D pairs (``benchmarks/train_sim_lifter.py``; recipe, metrics and
  git revision in the JSON beside it); shipped inside this plugin (``data/``), so it works offline. It
  takes **COCO-17**.

The two official files record ``trained_fps`` (Human3.6M's 50 Hz), so a lifter warns when fed another
rate; mmpose's do not (its Human3.6M preprocessing's frame rate is not checked here), nor does an
uncatalogued file unless hipkin wrote it.

The official files pickle ``epoch``/``lr`` (and, from ``run.py``, a numpy ``random_state``) beside
``model_pos``: load them with ``safe_torch_load(path, allow=VIDEOPOSE3D_ALLOWED_GLOBALS)``.
"""

from __future__ import annotations

from hipkin_core.hookspecs import hookimpl
from hipkin_core.weights import Weights

_OFFICIAL = "https://dl.fbaipublicfiles.com/video-pose-3d/"
_MMPOSE = "https://download.openmmlab.com/mmpose/body3d/videopose/"
_ARCHITECTURE = {
    "receptive_field": 243,
    "filter_widths": [3, 3, 3, 3, 3],
    "channels": 1024,
    "causal": False,
    "output_layout": "h36m17",
    "output": "camera space, metres, root-relative (pelvis = 0)",
    "input_normalisation": "x / w * 2 - [1, h / w] (VideoPose3D normalize_screen_coordinates)",
}
#: Human3.6M's video is 50 Hz and upstream's run.py trains on every frame (--downsample 1).
_H36M_RATE = {
    "trained_fps": [50.0],
    "trained_fps_source": "Human3.6M video, 50 Hz, every frame (run.py --downsample 1)",
}
_MMPOSE_LICENCE = "Apache-2.0 (mmpose); Human3.6M training data: non-commercial"

VIDEOPOSE3D_DETECTRON_COCO = Weights(
    name="videopose3d-h36m-detectron-coco",
    file_name="pretrained_h36m_detectron_coco.bin",
    urls=(_OFFICIAL + "pretrained_h36m_detectron_coco.bin",),
    sha256="d3219e005b50591f694da5cbaf6849f060d6b2cf895864a779f8a992ac63a232",
    size_bytes=67892577,
    layout="videopose3d",
    licence="CC BY-NC 4.0",
    stage="lifter",
    used_by="videopose3d",
    description=(
        "VideoPose3D, 243 frames, trained on Human3.6M with COCO-17 input from Detectron (the in-the-wild model of "
        "INFERENCE.md); non-commercial use only"
    ),
    metadata={
        **_ARCHITECTURE,
        **_H36M_RATE,
        "input_layout": "coco17",
        "input_features": 2,
        "state_dict_keys": "model_pos: expand_conv, expand_bn, layers_conv.N, layers_bn.N, shrink",
        "checksum_source": (
            "measured and published by an independent project (one record; its size, 67,892,577 bytes, agrees "
            "with a second); the VideoPose3D authors publish no checksum"
        ),
    },
)

VIDEOPOSE3D_CPN = Weights(
    name="videopose3d-h36m-cpn",
    file_name="pretrained_h36m_cpn.bin",
    urls=(_OFFICIAL + "pretrained_h36m_cpn.bin",),
    sha256=None,
    layout="videopose3d",
    licence="CC BY-NC 4.0",
    stage="lifter",
    used_by="videopose3d",
    description=(
        "VideoPose3D, 243 frames, trained on Human3.6M with Human3.6M-ordered CPN 2D detections (46.8 mm MPJPE); "
        "no checksum is published; non-commercial use only"
    ),
    metadata={
        **_ARCHITECTURE,
        **_H36M_RATE,
        "input_layout": "h36m17",
        "input_features": 2,
        "state_dict_keys": "model_pos: expand_conv, expand_bn, layers_conv.N, layers_bn.N, shrink",
        "checksum_source": "none published",
    },
)


def _mmpose(name: str, file_name: str, input_note: str, mpjpe: float) -> Weights:
    prefix = file_name.rsplit("-", 1)[1].split("_", 1)[0]
    return Weights(
        name=name,
        file_name=file_name,
        urls=(_MMPOSE + file_name,),
        sha256=prefix,
        layout="mmpose-1.x",
        licence=_MMPOSE_LICENCE,
        stage="lifter",
        used_by="videopose3d",
        description=(
            f"mmpose's VideoPose3D (243 frames), {input_note}; {mpjpe} mm MPJPE on Human3.6M; checksum: the sha256 "
            "prefix in its file name"
        ),
        metadata={
            **_ARCHITECTURE,
            "input_layout": "h36m17",
            "input_features": 2,
            "state_dict_keys": (
                "state_dict: mmpose TCN backbone (backbone.expand_conv, backbone.tcn_blocks.N) + temporal regression "
                "head; saved in 2021 by mmpose 0.x, listed by the 1.x configs"
            ),
            "config": "configs/body_3d_keypoint/video_pose_lift/h36m/videopose3d_h36m.yml",
            "checksum_source": "first 8 hex digits of the sha256, in the file name (OpenMMLab publish_model)",
        },
    )


SIM_FILE = "videopose3d-sim-243f-64ch.pt"

VIDEOPOSE3D_SIM = Weights(
    name="videopose3d-sim",
    file_name=SIM_FILE,
    sha256="c81971df9845d0d89b3c5d75d29a59fa0ddf2f727eb1e5fd1fe91d0f2f630164",
    size_bytes=192087,
    package=("hipkin", "hipkin_plugins/lifters/data/" + SIM_FILE),
    layout="videopose3d",
    licence="CC BY-SA 4.0 (trained on simulator output driven by the CC BY-SA 4.0 Schwartz 2008 curves)",
    stage="lifter",
    used_by="videopose3d",
    description=(
        "hipkin's VideoPose3D (243 frames, 64 channels, fp16) trained on simulated walkers (AB and stiff-knee) "
        "seen by random cameras with ViTPose-like 2D errors; COCO-17 in; shipped with hipkin, the offline default"
    ),
    metadata={
        **_ARCHITECTURE,
        "channels": 64,
        "input_layout": "coco17",
        "input_features": 2,
        "state_dict_keys": "model_pos: expand_conv, expand_bn, layers_conv.N, layers_bn.N, shrink",
        "training": "benchmarks/train_sim_lifter.py; record: data/" + SIM_FILE.replace(".pt", ".json"),
        "checksum_source": "measured by hipkin when the file was trained (the JSON beside it records it too)",
    },
)

CATALOGUE: tuple[Weights, ...] = (
    VIDEOPOSE3D_DETECTRON_COCO,
    VIDEOPOSE3D_CPN,
    _mmpose(
        "videopose3d-h36m-cpn-mmpose",
        "videopose_h36m_243frames_fullconv_supervised_cpn_ft-88f5abbb_20210527.pth",
        "Human3.6M-ordered CPN 2D input (fine-tuned on Human3.6M)",
        47.9,
    ),
    _mmpose(
        "videopose3d-h36m-gt-mmpose",
        "videopose_h36m_243frames_fullconv_supervised-880bea25_20210527.pth",
        "Human3.6M-ordered ground-truth 2D input",
        37.6,
    ),
    VIDEOPOSE3D_SIM,
)


@hookimpl
def register_weights(register) -> None:
    for weights in CATALOGUE:
        register(weights)
