"""The identified inertial parameters of the Panda and the plant URDF built from them.

The numbers in :data:`IDENTIFIED_INERTIALS` are the per-link inertials of the Panda as carried
by MuJoCo Menagerie's ``franka_emika_panda/panda.xml`` (google-deepmind/mujoco_menagerie): masses
and centres of mass from the identification of Gaz, Cognetti, Oliva, Robuffo Giordano and De
Luca, IEEE RA-L 2019, with full, physically valid inertia tensors, in Franka's link frames (the
frames of example-robot-data's URDF). Hand and fingers are Franka's nominal values.

Measured with example-robot-data 6.0.0: its ``panda.urdf`` (the controller's model) already
carries these values digit for digit, so the generated plant URDF does not differ from the
model in its rigid-body part unless a payload or ``mismatch`` is applied (docs/design.md,
"Executor: the realistic plant"). The URDF is still generated from the identified table, so
that the plant's dynamics are stated here and a model file that drifts from them is noticed by
a test, not silently shared.

:func:`plant_urdf` writes example-robot-data's URDF with these inertials, an optional payload
link and optional mass/inertia scale factors into a cache folder, keyed by the content's hash:
generated, cached, never edited by hand.
"""

from __future__ import annotations

import hashlib
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Inertial:
    """A link's mass (kg), centre of mass in the link frame (m) and inertia about it (kg m^2).

    ``inertia`` is ``(ixx, iyy, izz, ixy, ixz, iyz)`` in the link frame's axes.
    """

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]

    def tensor(self) -> np.ndarray:
        """The 3x3 inertia tensor about the centre of mass (kg m^2)."""
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


#: URDF link name -> identified inertial (Menagerie panda.xml, commit 1b428b0; see module doc).
IDENTIFIED_INERTIALS: dict[str, Inertial] = {
    "panda_link0": Inertial(0.629769, (-0.041018, -0.00014, 0.049974),
                            (0.00315, 0.00388, 0.004285, 8.2904e-7, 0.00015, 8.2299e-6)),
    "panda_link1": Inertial(4.970684, (0.003875, 0.002081, -0.04762),
                            (0.70337, 0.70661, 0.0091170, -0.00013900, 0.0067720, 0.019169)),
    "panda_link2": Inertial(0.646926, (-0.003141, -0.02872, 0.003495),
                            (0.0079620, 2.8110e-2, 2.5995e-2, -3.925e-3, 1.0254e-2, 7.04e-4)),
    "panda_link3": Inertial(3.228604, (2.7518e-2, 3.9252e-2, -6.6502e-2),
                            (3.7242e-2, 3.6155e-2, 1.083e-2, -4.761e-3, -1.1396e-2, -1.2805e-2)),
    "panda_link4": Inertial(3.587895, (-5.317e-2, 1.04419e-1, 2.7454e-2),
                            (2.5853e-2, 1.9552e-2, 2.8323e-2, 7.796e-3, -1.332e-3, 8.641e-3)),
    "panda_link5": Inertial(1.225946, (-1.1953e-2, 4.1065e-2, -3.8437e-2),
                            (3.5549e-2, 2.9474e-2, 8.627e-3, -2.117e-3, -4.037e-3, 2.29e-4)),
    "panda_link6": Inertial(1.666555, (6.0149e-2, -1.4117e-2, -1.0517e-2),
                            (1.964e-3, 4.354e-3, 5.433e-3, 1.09e-4, -1.158e-3, 3.41e-4)),
    "panda_link7": Inertial(7.35522e-01, (1.0517e-2, -4.252e-3, 6.1597e-2),
                            (1.2516e-2, 1.0027e-2, 4.815e-3, -4.28e-4, -1.196e-3, -7.41e-4)),
}
#: Links whose masses and inertias ``mismatch`` scales (the arm's seven moving links).
SCALED_LINKS = tuple(f"panda_link{i}" for i in range(1, 8))
#: Link the payload is fixed to; its centre of mass is given in this link's frame.
PAYLOAD_PARENT = "panda_hand"
#: Radius of the solid sphere whose inertia the payload gets (m): a spoonful of food is a few
#: centimetres across; the payload's effect is dominated by its mass at its lever arm.
PAYLOAD_RADIUS_M = 0.02


@dataclass(frozen=True)
class Payload:
    """A mass fixed to the hand: ``mass_kg`` (kg) at ``com_m`` (m, in the ``panda_hand`` frame)."""

    mass_kg: float
    com_m: tuple[float, float, float]

    def inertial(self) -> Inertial:
        """A solid sphere of :data:`PAYLOAD_RADIUS_M` about its centre."""
        i = 0.4 * self.mass_kg * PAYLOAD_RADIUS_M ** 2
        return Inertial(self.mass_kg, tuple(self.com_m), (i, i, i, 0.0, 0.0, 0.0))


def is_physical(inertial: Inertial) -> bool:
    """Positive mass, positive definite tensor and the triangle inequalities on its
    principal moments (``I1 + I2 >= I3`` for every permutation)."""
    moments = np.linalg.eigvalsh(inertial.tensor())
    a, b, c = moments
    return bool(inertial.mass > 0 and moments.min() > 0 and a + b >= c and a + c >= b
                and b + c >= a)


def _set_inertial(link: ET.Element, inertial: Inertial) -> None:
    for old in link.findall("inertial"):
        link.remove(old)
    node = ET.SubElement(link, "inertial")
    ET.SubElement(node, "origin", rpy="0 0 0", xyz=" ".join(repr(float(x)) for x in inertial.com))
    ET.SubElement(node, "mass", value=repr(float(inertial.mass)))
    ixx, iyy, izz, ixy, ixz, iyz = (repr(float(x)) for x in inertial.inertia)
    ET.SubElement(node, "inertia", ixx=ixx, ixy=ixy, ixz=ixz, iyy=iyy, iyz=iyz, izz=izz)


def build_urdf_text(source: str | Path, inertials: Mapping[str, Inertial],
                    payload: Payload | None = None,
                    mass_scale: Mapping[str, float] | None = None) -> str:
    """The URDF text of ``source`` with ``inertials`` written in, each link in ``mass_scale``
    scaled (mass and tensor by the same factor, centre of mass kept), and ``payload`` as a fixed
    link on :data:`PAYLOAD_PARENT`. Mesh paths ``package://example-robot-data/...`` are made
    absolute so that the file loads from anywhere.
    """
    source = Path(source)
    share = source.parents[3]  # .../share/example-robot-data/robots/panda_description/urdf
    tree = ET.parse(source)
    root = tree.getroot()
    links = {link.get("name"): link for link in root.findall("link")}
    for name, inertial in inertials.items():
        if name not in links:
            raise ValueError(f"{source} has no link {name!r}")
        scale = (mass_scale or {}).get(name, 1.0)
        _set_inertial(links[name], Inertial(inertial.mass * scale, inertial.com,
                                            tuple(scale * x for x in inertial.inertia)))
    for name in mass_scale or {}:
        if name not in inertials:
            raise ValueError(f"mass_scale names {name!r}, which has no identified inertial")
    if payload is not None and payload.mass_kg > 0:
        link = ET.SubElement(root, "link", name="payload")
        _set_inertial(link, Inertial(payload.mass_kg, (0.0, 0.0, 0.0),
                                     payload.inertial().inertia))
        joint = ET.SubElement(root, "joint", name="payload_joint", type="fixed")
        ET.SubElement(joint, "parent", link=PAYLOAD_PARENT)
        ET.SubElement(joint, "child", link="payload")
        ET.SubElement(joint, "origin", rpy="0 0 0",
                      xyz=" ".join(repr(float(x)) for x in payload.com_m))
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        if filename.startswith("package://example-robot-data/"):
            mesh.set("filename", str(share / filename[len("package://example-robot-data/"):]))
    return ET.tostring(root, encoding="unicode")


def cache_dir() -> Path:
    """Where generated URDFs are kept: ``$XDG_CACHE_HOME/writhe-promp/plant`` (default
    ``~/.cache``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "writhe-promp" / "plant"


def plant_urdf(source: str | Path, *, inertials: Mapping[str, Inertial] | None = None,
               payload: Payload | None = None,
               mass_scale: Mapping[str, float] | None = None) -> Path:
    """Generate (once) and return the path of the plant's URDF; see :func:`build_urdf_text`.

    ``inertials`` defaults to :data:`IDENTIFIED_INERTIALS`. The file is named by the hash of its
    text and written atomically, so concurrent runs share it safely.
    """
    text = build_urdf_text(source, IDENTIFIED_INERTIALS if inertials is None else inertials,
                           payload, mass_scale)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    folder = cache_dir()
    path = folder / f"panda_plant_{digest}.urdf"
    if not path.exists():
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f".{path.name}.{os.getpid()}.tmp"
        tmp.write_text(text)
        os.replace(tmp, path)
    return path


def load_payload(mass_kg: float, com_m: Sequence[float]) -> Payload | None:
    """A :class:`Payload`, or None for a zero mass."""
    return Payload(float(mass_kg), tuple(float(x) for x in com_m)) if mass_kg > 0 else None


__all__ = ["IDENTIFIED_INERTIALS", "PAYLOAD_PARENT", "PAYLOAD_RADIUS_M", "SCALED_LINKS",
           "Inertial", "Payload", "build_urdf_text", "cache_dir", "is_physical", "load_payload",
           "plant_urdf"]
