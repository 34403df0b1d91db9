"""The pick-cube MJCF scene: gymnasium-robotics' Franka Panda (MIT) on a table with a cube and a goal marker.

The arm's model (meshes, kinematic chain, finger classes) is read from the installed ``gymnasium-robotics``
package (``envs/assets/kitchen_franka/franka_assets``, adapted by its authors from Vikash Kumar's Apache-2.0
``franka`` model); nothing is downloaded. The scene around it is written here:

* the arm is driven like Meta-World's Sawyer: a mocap body welded to the last link (the arm's joint actuators are
  left out; gravity compensation on), and two position actuators on the fingers;
* a ``tcp`` site between the finger pads, a ``gripperPOV`` camera on the hand (so collection's gripper-camera
  jitter applies), and scene cameras named as Meta-World's (``corner``, ``corner2``, ``corner3``, ``corner4``,
  ``topview``). The ``corner*`` cameras are mounted rolled by 180 degrees, exactly as Meta-World's are, so the one
  ``RenderSpec.rotate180`` rule turns both suites' frames upright and one spec renders a mixed dataset.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import numpy as np

CUBE_HALF = 0.02  # m; a 4 cm cube (ManiSkill's PickCube uses 2 cm half-size too)
TABLE_TOP = 0.0  # the robot stands on the table top, z = 0
TCP_IN_HAND = 0.24  # m along the last link's z axis: between the finger pads, 2 cm above the fingertips
# Scene cameras: (name, position, look-at point, rolled by 180 degrees as Meta-World's corner cameras are)
SCENE_CAMERAS: tuple[tuple[str, tuple[float, ...], tuple[float, ...], bool], ...] = (
    ("corner", (0.9, -0.38, 0.38), (0.47, 0.0, 0.1), True),
    ("corner2", (0.9, 0.38, 0.38), (0.47, 0.0, 0.1), True),
    ("corner3", (0.35, -0.6, 0.42), (0.5, 0.0, 0.1), True),
    ("corner4", (0.35, 0.6, 0.42), (0.5, 0.0, 0.1), True),
    ("topview", (0.5, 0.0, 1.0), (0.5, 0.0, 0.0), False),
)


def franka_assets_dir() -> Path:
    """The Franka model folder of the installed gymnasium-robotics (found without importing the package).

    Returns:
        The ``franka_assets`` folder (``chain.xml``, ``assets.xml``, ``meshes/``).

    Raises:
        ImportError: gymnasium-robotics is not installed.
        FileNotFoundError: it ships another layout (before 1.2).
    """
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("the pick-cube env needs the Franka model shipped in gymnasium-robotics (MIT): "
                          "pip install gymnasium-robotics")
    root = Path(next(iter(spec.submodule_search_locations))) / "envs" / "assets" / "kitchen_franka" / "franka_assets"
    if not (root / "chain.xml").is_file():
        raise FileNotFoundError(f"{root} has no chain.xml: this gymnasium-robotics version ships another layout; "
                                "install gymnasium-robotics>=1.2")
    return root


def _inner(xml: str) -> str:
    """The content of a ``<mujocoinclude>`` file, without its wrapper and comments."""
    xml = re.sub(r"<!--.*?-->", "", xml, flags=re.S)
    return re.sub(r"</?mujocoinclude>", "", xml).strip()


def _xyaxes(pos: np.ndarray, target: np.ndarray, roll180: bool, up: np.ndarray | None = None) -> str:
    """MuJoCo camera ``xyaxes`` looking from ``pos`` at ``target`` (image up along world z unless ``up``)."""
    f = (target - pos) / np.linalg.norm(target - pos)
    up = np.array([0.0, 0.0, 1.0]) if up is None else up
    x = np.cross(f, up)
    x /= np.linalg.norm(x)
    y = np.cross(-f, x)  # camera z is -f; y = z x x
    if roll180:
        x, y = -x, -y
    return " ".join(f"{v:.6f}" for v in (*x, *y))


def _cameras() -> str:
    out = []
    for name, pos, target, roll in SCENE_CAMERAS:
        p, t = np.asarray(pos), np.asarray(target)
        up = np.array([1.0, 0.0, 0.0]) if name == "topview" else None  # looking straight down: robot at the bottom
        out.append(f'<camera name="{name}" pos="{" ".join(map(str, pos))}" xyaxes="{_xyaxes(p, t, roll, up)}" '
                   f'fovy="50"/>')
    return "\n    ".join(out)


def _hand_extras() -> str:
    """TCP site and the hand camera, in the last link's frame (z points from the wrist to the fingertips)."""
    # The camera sits beside the hand, off the finger axis, looking along the gripper at a point past the tips.
    pos = np.array([0.055, -0.055, 0.10])
    xy = _xyaxes(pos, np.array([0.0, 0.0, 0.36]), False, up=np.array([0.707, -0.707, 0.0]))
    return (f'<site name="tcp" pos="0 0 {TCP_IN_HAND}" size="0.005" rgba="1 1 0 0" group="5"/>\n'
            f'<camera name="gripperPOV" pos="{pos[0]} {pos[1]} {pos[2]}" xyaxes="{xy}" fovy="75"/>')


def scene_xml(assets: Path | None = None) -> str:
    """The whole scene as one MJCF string.

    Args:
        assets: the Franka model folder; None: :func:`franka_assets_dir`.

    Returns:
        The MJCF (mesh files are read from ``assets``).

    Raises:
        ValueError: the arm's ``chain.xml`` has no ``end_effector`` site.

    Example:
        >>> import mujoco
        >>> model = mujoco.MjModel.from_xml_string(scene_xml())
        >>> [model.camera(i).name for i in range(model.ncam)][:2]
        ['corner', 'corner2']
    """
    assets = assets or franka_assets_dir()
    asset_xml = _inner((assets / "assets.xml").read_text())
    asset_xml = re.sub(r"<option[^>]*/>", "", asset_xml)
    asset_xml = re.sub(r'meshdir="[^"]*"', f'meshdir="{(assets / "meshes").as_posix()}"', asset_xml)
    chain = _inner((assets / "chain.xml").read_text())
    anchor = re.search(r"<site name=.end_effector.[^>]*/>", chain)
    if anchor is None:
        raise ValueError(f"{assets / 'chain.xml'} has no end_effector site to attach the TCP and hand camera to")
    site = anchor.group(0).replace("<site ", "<site group='5' ")  # a reference site: not in any camera's frames
    chain = chain[:anchor.start()] + site + "\n" + _hand_extras() + chain[anchor.end():]
    h = CUBE_HALF
    return f"""<mujoco model="rdino_pick_cube">
  {asset_xml}
  <option timestep="{1 / 600:.8f}" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual><global offwidth="1024" offheight="1024"/><quality shadowsize="2048"/></visual>
  <asset>
    <texture name="floor_tex" type="2d" builtin="checker" rgb1=".25 .27 .3" rgb2=".2 .22 .25" width="256"
             height="256"/>
    <material name="floor_mat" texture="floor_tex" texrepeat="6 6"/>
    <texture name="table_tex" type="2d" builtin="flat" rgb1=".62 .5 .38" width="16" height="16"/>
    <material name="table_mat" texture="table_tex" specular="0.1"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1=".75 .8 .85" rgb2=".35 .4 .45" width="64" height="64"/>
  </asset>
  <worldbody>
    <light pos="0.5 -0.6 2.0" dir="0 0.3 -1" diffuse=".7 .7 .7" specular=".2 .2 .2"/>
    <light pos="0.5 0.8 2.0" dir="0 -0.4 -1" diffuse=".5 .5 .5" specular=".1 .1 .1"/>
    <geom name="floor" type="plane" pos="0 0 -0.76" size="3 3 0.1" material="floor_mat"/>
    <geom name="table" type="box" pos="0.45 0 -0.03" size="0.8 1.0 0.03" material="table_mat"
          friction="1 0.005 0.0001"/>
    <geom name="table_leg" type="box" pos="0.45 0 -0.4" size="0.7 0.9 0.34" rgba=".45 .36 .28 1" contype="0"
          conaffinity="0"/>
    {_cameras()}
    <body name="robot_base" pos="0 0 {TABLE_TOP}">
      {chain}
    </body>
    <body name="mocap" mocap="true" pos="0.45 0 0.5"/>
    <body name="cube" pos="0.5 0 {h}">
      <freejoint name="cube_joint"/>
      <geom name="cube" type="box" size="{h} {h} {h}" rgba=".85 .15 .12 1" mass="0.1" friction="1.2 0.01 0.0001"
            condim="4"/>
    </body>
    <site name="goal" pos="0.5 0.1 0.2" size="{h}" rgba=".1 .8 .2 .45" type="sphere"/>
  </worldbody>
  <equality>
    <weld name="hand_weld" body1="mocap" body2="panda0_link7" relpose="0 0 0 1 0 0 0" solref="0.01 1"/>
  </equality>
  <actuator>
    <position name="finger_left" joint="robot:panda0_finger_joint1" class="panda_finger" kp="500" forcerange="-70 70"
              ctrlrange="0 0.04"/>
    <position name="finger_right" joint="robot:panda0_finger_joint2" class="panda_finger" kp="500"
              forcerange="-70 70" ctrlrange="0 0.04"/>
  </actuator>
</mujoco>
"""
