"""The published ViTPose checkpoints and the BlazePose GHUM models (:mod:`.blazepose_catalog`): the
weights registry's entries (YOLO11n-pose is in the detectors plugin, with the rest of the YOLO family).

- ViTPose S/B/L/H, COCO-17, 256x192, classic decoder, in both published layouts:
  ``vitpose-*-original`` are the ViTPose repository's own checkpoints (mmpose 0.x key names,
  ``backbone.blocks.*`` / ``keypoint_head.*``). They are published only as OneDrive share links,
  which serve a web page rather than the file, and without checksums: download them by hand from
  ``page`` and ``hipkin models import`` them. ``vitpose-*-mmpose`` are mmpose 1.x's checkpoints
  (``backbone.layers.*`` / ``head.*``), direct downloads whose file names carry the first 8 hex
  digits of their sha256 (OpenMMLab's ``publish_model`` convention), which is what is verified.
"""

from __future__ import annotations

from hipkin_core.hookspecs import hookimpl
from hipkin_core.weights import Weights
from hipkin_plugins.pose2d.blazepose_catalog import CATALOGUE as BLAZEPOSE

# size: (embed dim, depth, heads, ViTPose repo OneDrive link (classic decoder, COCO), mmpose 1.x file)
_VITPOSE = {
    "small": (
        384,
        12,
        12,
        "https://1drv.ms/u/s!AimBgYV7JjTlgccifT1XlGRatxg3vw?e=9wz7BY",
        "td-hm_ViTPose-small_8xb64-210e_coco-256x192-62d7a712_20230314.pth",
    ),
    "base": (
        768,
        12,
        12,
        "https://1drv.ms/u/s!AimBgYV7JjTlgSMjp1_NrV3VRSmK?e=Q1uZKs",
        "td-hm_ViTPose-base_8xb64-210e_coco-256x192-216eae50_20230314.pth",
    ),
    "large": (
        1024,
        24,
        16,
        "https://1drv.ms/u/s!AimBgYV7JjTlgSd9k_kuktPtiP4F?e=K7DGYT",
        "td-hm_ViTPose-large_8xb64-210e_coco-256x192-53609f55_20230314.pth",
    ),
    "huge": (
        1280,
        32,
        16,
        "https://1drv.ms/u/s!AimBgYV7JjTlgShLMI-kkmvNfF_h?e=dEhGHe",
        "td-hm_ViTPose-huge_8xb64-210e_coco-256x192-e32adcd4_20230314.pth",
    ),
}
_COCO_AP = {  # COCO val2017 AP with a 56 AP person detector: (ViTPose repo, mmpose 1.x model zoo)
    "small": (73.8, 73.9),
    "base": (75.8, 75.7),
    "large": (78.3, 78.2),
    "huge": (79.1, 78.8),
}
_MMPOSE_BASE = "https://download.openmmlab.com/mmpose/v1/body_2d_keypoint/topdown_heatmap/coco/"
_VITPOSE_PAGE = (
    "https://github.com/ViTAE-Transformer/ViTPose#results-from-this-repo-on-ms-coco-val-set-single-task-training"
)


def _architecture(size: str) -> dict[str, object]:
    dim, depth, heads, _, _ = _VITPOSE[size]
    return {
        "embed_dim": dim,
        "depth": depth,
        "heads": heads,
        "patch_size": 16,
        "input_size_hw": [256, 192],
        "heatmap_size_hw": [64, 48],
        "decoder": "classic (2 deconvolutions, 256 channels)",
        "keypoints": "coco17",
        "training_data": "COCO train2017",
    }


def _vitpose_original(size: str) -> Weights:
    _, _, _, share_link, _ = _VITPOSE[size]
    return Weights(
        name=f"vitpose-{size}-original",
        file_name=f"vitpose-{size}-coco-256x192.pth",
        page=share_link,
        sha256=None,
        layout="vitpose-original",
        licence="Apache-2.0",
        stage="pose2d",
        used_by=f"vitpose-{size}",
        description=(
            f"ViTPose-{size[0].upper()} (ViTPose repository, classic decoder, COCO 256x192); published only as a "
            "OneDrive share link without a checksum: download it by hand, then `hipkin models import` "
            "(stored under this file name whatever the download was called)"
        ),
        metadata={
            **_architecture(size),
            "coco_val_ap": _COCO_AP[size][0],
            "state_dict_keys": "state_dict: backbone.patch_embed.proj, backbone.blocks.N, keypoint_head.*",
            "source": _VITPOSE_PAGE,
            "checksum_source": "none published",
        },
    )


def _vitpose_mmpose(size: str) -> Weights:
    _, _, _, _, file_name = _VITPOSE[size]
    prefix = file_name.rsplit("-", 1)[1].split("_", 1)[0]
    return Weights(
        name=f"vitpose-{size}-mmpose",
        file_name=file_name,
        urls=(_MMPOSE_BASE + file_name,),
        sha256=prefix,
        layout="mmpose-1.x",
        licence="Apache-2.0",
        stage="pose2d",
        used_by=f"vitpose-{size}",
        description=(
            f"ViTPose-{size[0].upper()} trained by mmpose 1.x (classic decoder, COCO 256x192); checksum: the sha256 "
            "prefix in its file name"
        ),
        metadata={
            **_architecture(size),
            "coco_val_ap": _COCO_AP[size][1],
            "state_dict_keys": "state_dict: backbone.patch_embed.projection, backbone.layers.N, head.*",
            "config": f"configs/body_2d_keypoint/topdown_heatmap/coco/td-hm_ViTPose-{size}_8xb64-210e_coco-256x192.py",
            "checksum_source": "first 8 hex digits of the sha256, in the file name (OpenMMLab publish_model)",
        },
    )


_SIZES = ("small", "base", "large", "huge")

CATALOGUE: tuple[Weights, ...] = (
    *(_vitpose_original(size) for size in _SIZES),
    *(_vitpose_mmpose(size) for size in _SIZES),
    *BLAZEPOSE,
)


@hookimpl
def register_weights(register) -> None:
    for weights in CATALOGUE:
        register(weights)
