"""The record of how pixels are made: :class:`RenderSpec` (and the :class:`VirtualCamera` s it may define).

Everything that shapes the pixels the encoder sees (cameras, resolution, quality flags, flips, camera-pose
jitter) lives in a :class:`RenderSpec` that datasets and model configs store; the shaping wrappers render from
the model's spec, so a model never scores frames rendered differently from its training data. Plain data (no
MuJoCo), so task specs, configs and ``import rewarding_dino_gym`` read it without loading a renderer; the
renderer that obeys it is :mod:`rewarding_dino_gym.rendering.renderer`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from rewarding_dino_gym.common.defaults import DEFAULT_IMAGE_SIZE
from rewarding_dino_gym.rendering.meshes import check_keep

GRIPPER_CAMERA = "gripperPOV"
METAWORLD_CAMERAS = ("topview", "corner", "corner2", "corner3", "corner4", "behindGripper", "gripperPOV")
UPSIDE_DOWN = ("corner", "corner2", "corner3", "corner4")
#: A model's two views by default (the RL heads'): the gripper camera and the corner one.
DEFAULT_CAMERAS = (GRIPPER_CAMERA, "corner")
#: The paper's three views, which collection records by default (a head may train on any subset).
PAPER_CAMERAS = (GRIPPER_CAMERA, "corner", "corner2")



@dataclass(frozen=True)
class VirtualCamera:
    """A camera the model does not name, recorded in the :class:`RenderSpec` like any other pixel setting.

    Three kinds: a free camera (``lookat``, ``distance``, ``azimuth``, ``elevation``); a camera tracking a body's
    position (``track_body``, same angles); or a camera rigidly fixed to a body (``body``, at ``body_pos`` with
    orientation ``body_quat`` in the body's frame, MuJoCo's camera convention: it looks along its -z axis, +y up; the
    model's default field of view), e.g. a gripper view for an env that names none.

    Attributes:
        lookat: the point looked at, world frame (m); free cameras only.
        distance: from ``lookat`` (m).
        azimuth: viewing angle about the vertical (degrees, MuJoCo's free-camera convention).
        elevation: viewing angle above the horizontal (degrees; negative looks down).
        track_body: follow this body's position (MuJoCo's tracking camera), keeping the viewing angles.
        body: fix the camera to this body (position and orientation).
        body_pos: the camera's position in the body's frame (m).
        body_quat: the camera's orientation in the body's frame (w, x, y, z).

    Raises:
        ValueError: ``lookat``/``body_pos`` not 3-d, ``body_quat`` not 4-d, ``distance <= 0``, or both ``body``
            and ``track_body``.

    Example:
        >>> VirtualCamera(lookat=(0.0, 0.6, 0.1), distance=1.2, azimuth=90, elevation=-30).lookat
        (0.0, 0.6, 0.1)
    """

    lookat: tuple[float, float, float] = (0.0, 0.0, 0.0)
    distance: float = 1.0
    azimuth: float = 90.0
    elevation: float = -45.0
    track_body: str | None = None
    body: str | None = None
    body_pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    body_quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("lookat", "body_pos", "body_quat"):
            object.__setattr__(self, name, tuple(float(x) for x in getattr(self, name)))
        if len(self.lookat) != 3 or len(self.body_pos) != 3 or len(self.body_quat) != 4 or self.distance <= 0:
            raise ValueError(f"a VirtualCamera needs 3-d lookat/body_pos, a 4-d body_quat and distance > 0, got "
                             f"{self.lookat}, {self.body_pos}, {self.body_quat}, {self.distance}")
        if self.body is not None and self.track_body is not None:
            raise ValueError("a VirtualCamera is fixed to a body or tracks one, not both")


@dataclass
class RenderSpec:
    """How frames are rendered. Stored in datasets and model configs.

    Attributes:
        cameras: named MuJoCo cameras (or :attr:`virtual_cameras`), in view order.
        width: pixels.
        height: pixels.
        fast: shadows, reflections and MSAA off (~10x faster; a model must be scored with what it was trained on).
        rotate180: cameras whose frames are turned 180 degrees (Meta-World's corner cameras are upside down).
        gripper_camera: the camera whose pose is jittered per episode during collection.
        jitter_pos: per-axis uniform position offset bound in metres (0 = off).
        jitter_rot_deg: per-axis uniform rotation offset bound in degrees (0 = off).
        mesh_keep: fraction of each visual mesh's triangles kept (1 = the full meshes, the paper's look; e.g. 0.2:
            quadric-decimated meshes, see :mod:`.meshes`). Rendering only: physics keeps the full meshes.
            Records written before this field existed have 1 (``to_dict`` leaves 1 out, so they stay equal).
        virtual_cameras: camera name -> :class:`VirtualCamera`, for cameras the model does not name (a JSON
            object on the command line, e.g. {"front": {"lookat": [0, 0.6, 0.1], "distance": 1.2}}); left out of
            ``to_dict`` when empty, so older records stay equal.

    Raises:
        ValueError: no camera, a camera twice, a non-positive size, a negative jitter bound or ``mesh_keep``
            outside (0, 1].

    Example:
        >>> spec = RenderSpec(cameras=("gripperPOV", "corner2"), width=512, height=512)
        >>> spec.pixels_match(RenderSpec(width=224, height=224))
        ['width', 'height']
    """

    cameras: tuple[str, ...] = DEFAULT_CAMERAS
    width: int = DEFAULT_IMAGE_SIZE
    height: int = DEFAULT_IMAGE_SIZE
    fast: bool = True
    rotate180: tuple[str, ...] = UPSIDE_DOWN
    gripper_camera: str = GRIPPER_CAMERA
    jitter_pos: float = 0.0
    jitter_rot_deg: float = field(default=0.0, metadata={"flags": ("--jitter-rot",)})
    mesh_keep: float = 1.0
    virtual_cameras: dict[str, VirtualCamera] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.cameras = tuple(self.cameras)
        self.rotate180 = tuple(self.rotate180)
        self.virtual_cameras = {str(k): v if isinstance(v, VirtualCamera) else VirtualCamera(**v)
                                for k, v in dict(self.virtual_cameras).items()}
        if not self.cameras:
            raise ValueError("RenderSpec.cameras must name at least one camera")
        if len(set(self.cameras)) != len(self.cameras):
            raise ValueError(f"RenderSpec.cameras has duplicates: {list(self.cameras)}")
        if self.width < 1 or self.height < 1:
            raise ValueError(f"render size must be positive, got {self.width}x{self.height}")
        if self.jitter_pos < 0 or self.jitter_rot_deg < 0:
            raise ValueError("jitter bounds must be >= 0")

        self.mesh_keep = check_keep(self.mesh_keep)

    def to_dict(self) -> dict[str, Any]:
        """The spec as a JSON-able dict (what datasets and heads record).

        Returns:
            Field name -> value (tuples as lists; ``mesh_keep`` 1 and empty ``virtual_cameras`` left out).
        """
        d = asdict(self)
        d["cameras"], d["rotate180"] = list(self.cameras), list(self.rotate180)
        if d["mesh_keep"] == 1.0:  # the field's default: records from before it existed stay byte-equal
            del d["mesh_keep"]
        if not self.virtual_cameras:
            del d["virtual_cameras"]
        else:
            d["virtual_cameras"] = {k: {**asdict(v), **{f: list(getattr(v, f)) for f in ("lookat", "body_pos",
                                                                                        "body_quat")}}
                                    for k, v in self.virtual_cameras.items()}
        return d

    def pixels_match(self, other: RenderSpec) -> list[str]:
        """The pixel settings (all but camera choice and jitter bounds) in which two specs differ.

        Args:
            other: the other spec.

        Returns:
            The fields whose values differ; [] when the pixels agree.
        """
        keys = ("width", "height", "fast", "rotate180", "mesh_keep", "virtual_cameras")
        return [k for k in keys if getattr(self, k) != getattr(other, k)]

    def with_cameras(self, cameras: tuple[str, ...] | list[str]) -> RenderSpec:
        """The same pixels from other cameras.

        Args:
            cameras: the cameras, in view order.

        Returns:
            A new spec.

        Example:
            >>> RenderSpec().with_cameras(["corner2"]).cameras
            ('corner2',)
        """
        return RenderSpec(**{**self.to_dict(), "cameras": tuple(cameras)})

    def nominal(self) -> RenderSpec:
        """The same pixels without camera-pose jitter (jitter is training-data augmentation, not scoring).

        Returns:
            A new spec, ``jitter_pos`` and ``jitter_rot_deg`` 0.
        """
        return RenderSpec(**{**self.to_dict(), "jitter_pos": 0.0, "jitter_rot_deg": 0.0})
