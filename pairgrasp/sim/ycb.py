"""Real scanned objects for the simulation, in the pybullet-object-models layout
(github.com/eleramp/pybullet-object-models): one folder per object holding ``model.urdf`` (mass,
inertia, friction) and the meshes its ``<visual>`` and ``<collision>`` name (the YCB set's
``collision_vhacd.obj`` and ``textured_simple_reoriented.obj``), as the repository keeps them
under ``pybullet_object_models/ycb_objects/``.

An object is named ``ycb:FOLDER`` (the folder's absolute path) in trials and reports;
``ycb:DIR`` in ``--objects`` is every object folder of DIR, ``ycb:DIR/YcbBanana`` one of them.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from ..errors import InvalidParameter

PREFIX = "ycb:"
URDF = "model.urdf"


def is_ycb(name: str) -> bool:
    return name.startswith(PREFIX)


def check_folder(folder) -> Path:
    """The folder of one object, checked: its model.urdf parses, names a mass and at least one
    mesh, and every mesh it names exists. Raises InvalidParameter naming what is wrong."""
    folder = Path(folder).expanduser().resolve()
    urdf = folder / URDF
    if not urdf.is_file():
        raise InvalidParameter(f"{folder} is not an object folder: it has no {URDF}")
    try:
        root = ET.parse(urdf).getroot()
    except (ET.ParseError, OSError, UnicodeDecodeError) as exc:
        raise InvalidParameter(f"{urdf} is not readable URDF: {exc}") from None
    links = root.findall("link")
    if not links:
        raise InvalidParameter(f"{urdf} has no <link>")
    mass = root.find("link/inertial/mass")
    try:
        m = float(mass.get("value")) if mass is not None else float("nan")
    except (TypeError, ValueError):
        m = float("nan")
    if not m > 0:
        raise InvalidParameter(f"{urdf} gives no positive <inertial><mass> for its object")
    meshes = root.findall("link/collision/geometry/mesh")
    if not meshes:
        raise InvalidParameter(f"{urdf} has no <collision> mesh")
    for mesh in meshes + root.findall("link/visual/geometry/mesh"):
        path = folder / (mesh.get("filename") or "")
        if not mesh.get("filename") or not path.is_file():
            raise InvalidParameter(f"{urdf} names the mesh {mesh.get('filename')!r}, "
                                   f"which is not in {folder}")
    return folder


def objects(spec: str) -> list[str]:
    """The object names of ``ycb:DIR`` (every sub-folder of DIR holding a model.urdf, sorted; DIR
    itself when it is one object's folder). Raises InvalidParameter for a missing folder, a
    folder with no object, or a bad object folder."""
    root = Path(spec[len(PREFIX):]).expanduser()
    if not root.is_dir():
        raise InvalidParameter(f"--objects {spec}: no such folder {root}")
    if (root / URDF).is_file():
        return [PREFIX + str(check_folder(root))]
    folders = sorted(d for d in root.iterdir() if d.is_dir() and (d / URDF).is_file())
    if not folders:
        raise InvalidParameter(f"--objects {spec}: {root} holds no object folder (a folder with "
                               f"a {URDF}, the pybullet-object-models layout)")
    return [PREFIX + str(check_folder(d)) for d in folders]


def urdf_of(name: str) -> str:
    """The model.urdf of the object ``ycb:FOLDER``."""
    return str(Path(name[len(PREFIX):]) / URDF)


def label(name: str) -> str:
    """A short name for tables: the folder's name (YcbBanana)."""
    return Path(name[len(PREFIX):]).name if is_ycb(name) else name
