"""Named keypoint layouts: which joint sits at which index, its skeleton edges, and derivable joints.

Joint names come from the shared vocabulary (:mod:`hipkin_core.joints`), so ``left_hip`` means the
same in ``coco17``, ``h36m17`` and a plugin's 308-point layout, and stages look joints up by name.
A layout may also say how to *derive* a joint it lacks from joints it has (``coco17``: the pelvis is
the midpoint of the hips), so a stage that needs a pelvis works on COCO keypoints.

The two layouts of the built-in models (``coco17``, ``h36m17``) are core constants. Layouts that
plugins add through the ``register_layouts`` hook live on the :class:`~hipkin_core.plugins.Registry`
that loaded them (``registry.layout("sapiens308")``); nothing here is global or discovered on demand.

COCO-17 → H36M-17 (for lifters trained on H36M-ordered 2D), by joint name
---------------------------------------------------------------------------

The twelve limb joints match by name. The five H36M joints COCO lacks are the coco17 layout's derived
joints, after mmpose's ``convert_keypoint_definition`` (``mmpose/apis/inference_3d.py``) where it has
one: pelvis = mean of the hips, thorax = mean of the shoulders, spine = mean(pelvis, thorax) (that is,
the mean of both hips and both shoulders), neck (H36M's ``neck_base``) = the nose. The head is the mean
of the *ears* here (the layout's existing rule) where mmpose takes the mean of the eyes. A derived
joint is missing where any of its sources is, and its 2D score is the lowest of its sources'.

Caveat: these are stand-ins, not the points an H36M-trained 2D model reports (the nose is not the base
of the neck); a lifter trained on H36M-ordered 2D (VideoPose3D's CPN checkpoint) fed this way was
reported to lift poorly (VideoPose3D issue #245: 78.5 mm MPJPE). Prefer a lifter trained on COCO-17
input (the Detectron COCO checkpoint, ``videopose3d-sim``) where there is one.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from hipkin_core.errors import ValidationError
from hipkin_core.joints import is_shared_joint, mirror_joint

JointNeed = str | tuple[str, ...]
"""A joint a stage needs: one name, or a tuple of alternatives (any one of them will do)."""


@dataclass(frozen=True)
class KeypointLayout:
    """The order and meaning of the K keypoints of a skeleton.

    ``joints``: K unique names. ``parents``: optional tree (index of each joint's parent, −1 for the
    root). ``edges``: skeleton edges as name pairs (default: the ``parents`` tree). ``derived``: joints
    this layout lacks but can compute as the mean of joints it has, e.g. ``{"pelvis": ("left_hip",
    "right_hip")}``.
    """

    name: str
    joints: tuple[str, ...]
    parents: tuple[int, ...] | None = None
    description: str = ""
    edges: tuple[tuple[str, str], ...] = ()
    derived: tuple[tuple[str, tuple[str, ...]], ...] = ()
    _index: dict[str, int] = field(init=False, repr=False, compare=False)
    _derived: dict[str, tuple[int, ...]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        owner = f"layout {self.name!r}"
        if not self.name or not isinstance(self.name, str):
            raise ValidationError(f"KeypointLayout.name: expected a non-empty string, found {self.name!r}")
        joints = tuple(self.joints)
        if not joints:
            raise ValidationError(f"{owner}: joints is empty")
        if len(set(joints)) != len(joints):
            duplicated = sorted({j for j in joints if joints.count(j) > 1})
            raise ValidationError(f"{owner}: joint names must be unique, found duplicates {duplicated}")
        index = {j: i for i, j in enumerate(joints)}
        parents = None if self.parents is None else tuple(int(p) for p in self.parents)
        if parents is not None:
            if len(parents) != len(joints):
                raise ValidationError(f"{owner}: parents has {len(parents)} entries, expected {len(joints)}")
            bad = [joints[i] for i, p in enumerate(parents) if not -1 <= p < len(joints) or p == i]
            if bad:
                raise ValidationError(f"{owner}: parents of {bad} are not indices of other joints (or -1)")
        edges = tuple((str(a), str(b)) for a, b in self.edges)
        if not edges and parents is not None:
            edges = tuple((joints[p], joints[i]) for i, p in enumerate(parents) if p >= 0)
        unknown = sorted({j for edge in edges for j in edge if j not in index})
        if unknown:
            raise ValidationError(f"{owner}: edges name joints {unknown} that the layout does not have")
        raw_derived = self.derived.items() if isinstance(self.derived, Mapping) else self.derived
        derived = tuple((str(name), tuple(sources)) for name, sources in raw_derived)
        derived_index: dict[str, tuple[int, ...]] = {}
        for name, sources in derived:
            if name in index:
                raise ValidationError(f"{owner}: derived joint {name!r} is already one of its joints")
            missing = [s for s in sources if s not in index]
            if not sources or missing:
                raise ValidationError(
                    f"{owner}: derived joint {name!r} must be the mean of joints of the layout; "
                    f"found sources {list(sources)}" + (f" (unknown: {missing})" if missing else "")
                )
            derived_index[name] = tuple(index[s] for s in sources)
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "edges", edges)
        object.__setattr__(self, "derived", derived)
        object.__setattr__(self, "_index", index)
        object.__setattr__(self, "_derived", derived_index)

    @property
    def num_joints(self) -> int:
        return len(self.joints)

    def has(self, *joints: str) -> bool:
        """Whether every one of ``joints`` is a keypoint of this layout (not derived)."""
        return all(j in self._index for j in joints)

    def provides(self, joint: str) -> bool:
        """Whether the layout has ``joint`` or can derive it."""
        return joint in self._index or joint in self._derived

    def missing(self, needs: Iterable[JointNeed]) -> list[str]:
        """The needs this layout cannot meet, as readable names (alternatives joined by ``|``)."""
        out = []
        for need in needs:
            options = (need,) if isinstance(need, str) else tuple(need)
            if not any(self.provides(o) for o in options):
                out.append("|".join(options))
        return out

    def index(self, joint: str) -> int:
        try:
            return self._index[joint]
        except KeyError:
            raise ValidationError(
                f"layout {self.name!r} has no joint {joint!r}; it has {', '.join(self.joints)}"
            ) from None

    def track(self, points: np.ndarray, joint: str) -> np.ndarray:
        """``points[..., k, :]`` of ``joint`` from an (..., K, D) array, or its derivation (a mean)."""
        if joint in self._index:
            return points[..., self._index[joint], :]
        sources = self._derived.get(joint)
        if sources is None:
            raise ValidationError(
                f"layout {self.name!r} has no joint {joint!r} and cannot derive it; it has {', '.join(self.joints)}"
            )
        return np.mean(points[..., list(sources), :], axis=-2)

    def shared_joints(self) -> tuple[str, ...]:
        """Joints whose names are words of the shared vocabulary (the ones other stages can rely on)."""
        return tuple(j for j in self.joints if is_shared_joint(j))

    def own_joints(self) -> tuple[str, ...]:
        """Joints with layout-specific names, outside the shared vocabulary."""
        return tuple(j for j in self.joints if not is_shared_joint(j))

    def flip_permutation(self) -> tuple[int, ...]:
        """Index permutation that swaps every ``left_*`` joint with its ``right_*`` twin."""
        return tuple(self._index.get(mirror_joint(j), i) for i, j in enumerate(self.joints))

    def __str__(self) -> str:
        return self.name


COCO17 = KeypointLayout(
    name="coco17",
    joints=(
        "nose",
        "left_eye",
        "right_eye",
        "left_ear",
        "right_ear",
        "left_shoulder",
        "right_shoulder",
        "left_elbow",
        "right_elbow",
        "left_wrist",
        "right_wrist",
        "left_hip",
        "right_hip",
        "left_knee",
        "right_knee",
        "left_ankle",
        "right_ankle",
    ),
    description="COCO keypoints order (mmpose configs/_base_/datasets/coco.py); ViTPose and YOLO-pose output",
    edges=(
        ("left_ankle", "left_knee"),
        ("left_knee", "left_hip"),
        ("right_ankle", "right_knee"),
        ("right_knee", "right_hip"),
        ("left_hip", "right_hip"),
        ("left_shoulder", "left_hip"),
        ("right_shoulder", "right_hip"),
        ("left_shoulder", "right_shoulder"),
        ("left_shoulder", "left_elbow"),
        ("right_shoulder", "right_elbow"),
        ("left_elbow", "left_wrist"),
        ("right_elbow", "right_wrist"),
        ("left_eye", "right_eye"),
        ("nose", "left_eye"),
        ("nose", "right_eye"),
        ("left_eye", "left_ear"),
        ("right_eye", "right_ear"),
        ("left_ear", "left_shoulder"),
        ("right_ear", "right_shoulder"),
    ),
    derived=(
        ("pelvis", ("left_hip", "right_hip")),
        ("thorax", ("left_shoulder", "right_shoulder")),
        ("head", ("left_ear", "right_ear")),
        # For H36M-input lifters (module docstring): mmpose's convert_keypoint_definition rule.
        ("spine", ("left_hip", "right_hip", "left_shoulder", "right_shoulder")),  # = mean(pelvis, thorax)
        ("neck", ("nose",)),
    ),
)


H36M17 = KeypointLayout(
    name="h36m17",
    joints=(
        "pelvis",
        "right_hip",
        "right_knee",
        "right_ankle",
        "left_hip",
        "left_knee",
        "left_ankle",
        "spine",
        "thorax",
        "neck",
        "head",
        "left_shoulder",
        "left_elbow",
        "left_wrist",
        "right_shoulder",
        "right_elbow",
        "right_wrist",
    ),
    parents=(-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 9, 8, 11, 12, 8, 14, 15),
    description="Human3.6M 17-joint skeleton as output by VideoPose3D (mmpose h36m.py; its 'neck_base' is 'neck')",
)

BUILTIN_LAYOUTS: Mapping[str, KeypointLayout] = {COCO17.name: COCO17, H36M17.name: H36M17}
"""The core's own layouts (those of the built-in models); plugins' layouts live on a Registry."""


def get_layout(layout: str | KeypointLayout, known: Mapping[str, KeypointLayout] | None = None) -> KeypointLayout:
    """Resolve ``layout``: a KeypointLayout is returned as is; a name is looked up in ``known`` (e.g.
    ``registry.layouts``) or else among the core's built-in layouts."""
    if isinstance(layout, KeypointLayout):
        return layout
    if not isinstance(layout, str):
        raise ValidationError(f"expected a KeypointLayout or a layout name, found {type(layout).__name__}")
    found = (known or {}).get(layout) or BUILTIN_LAYOUTS.get(layout)
    if found is None:
        names = ", ".join(sorted({*BUILTIN_LAYOUTS, *(known or {})}))
        raise ValidationError(
            f"unknown keypoint layout {layout!r}; known here: {names}. A plugin's layout is passed as its "
            f"KeypointLayout object, or looked up with registry.layout({layout!r})"
        )
    return found


def describe_needs(needs: Sequence[JointNeed]) -> str:
    return ", ".join(n if isinstance(n, str) else "|".join(n) for n in needs)


__all__ = ["BUILTIN_LAYOUTS", "COCO17", "H36M17", "JointNeed", "KeypointLayout", "describe_needs", "get_layout"]
