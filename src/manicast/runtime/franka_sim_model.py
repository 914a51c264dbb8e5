"""Build the mesh-free FR3 MuJoCo model that ``franka-sim`` needs to run offline.

``franka-sim`` loads its FR3 model through ``robot_descriptions``, which downloads it on first use
and fails offline. This script turns the URDF that ``franka-sim`` ships (``franka_sim/models/
fr3.urdf``) into an MJCF without meshes: visual and collision geometry are removed, the inertials
kept, and every joint gets armature 0.195 kg m^2 (the MuJoCo Menagerie ``franka_fr3_v2`` model's,
the model franka-sim's gains are made for) and damping 1 N m s/rad; the URDF has neither. franka-sim
servos a position command with an explicit PD torque (``kp`` 4,500-2,000 N m/rad, ``kd`` 450-200
N m s/rad) at its 1 ms step, and an explicit damping torque is stable only while ``dt kd / m`` stays
below 2 for every mode of the joint-space inertia ``m``: with armature 0.1 the largest eigenvalue of
``dt M^-1 Kd`` is 3.44 at franka-sim's home pose (joints 1 and 3 coaxial; the discrete servo's
spectral radius 2.46, so it diverges once a motion breaks the joints' 0.2 N m dry friction), with
0.195 it is 1.89 there and at most 1.9 over 300 random configurations (spectral radius 0.990, the
slow ``kp / kd`` pole). Point ``FR3_MJCF`` at the result.

It runs with the Python of franka-sim's own virtual environment (it needs ``mujoco``, nothing of
manicast)::

    .venv-franka-sim/bin/python src/manicast/runtime/franka_sim_model.py OUT.xml

The URDF is found in the installed ``franka_sim`` package unless ``--urdf`` is given.
"""

from __future__ import annotations

import argparse
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

#: Joint armature (kg m^2; the Menagerie fr3v2 value, see the module docstring) and damping (N m s / rad)
#: added to every joint.
ARMATURE = 0.195
DAMPING = 1.0


def mesh_free_urdf(urdf: str) -> str:
    """The URDF text without visual/collision elements, with MuJoCo compiler options added."""
    root = ET.fromstring(urdf)
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in list(link.findall(tag)):
                link.remove(element)
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(
        extension, "compiler", {"discardvisual": "true", "fusestatic": "false", "balanceinertia": "true"}
    )
    return ET.tostring(root, encoding="unicode")


def build(urdf_path: Path, out: Path) -> Path:
    """Write the mesh-free MJCF of ``urdf_path`` to ``out`` (needs ``mujoco``)."""
    import mujoco

    with tempfile.TemporaryDirectory() as tmp:
        stripped = Path(tmp) / "fr3_mesh_free.urdf"
        stripped.write_text(mesh_free_urdf(urdf_path.read_text(encoding="utf-8")), encoding="utf-8")
        model = mujoco.MjModel.from_xml_path(str(stripped))
        out.parent.mkdir(parents=True, exist_ok=True)
        mujoco.mj_saveLastXML(str(out), model)
    tree = ET.parse(out)
    for joint in tree.getroot().iter("joint"):
        joint.set("armature", str(ARMATURE))
        joint.set("damping", str(DAMPING))
    tree.write(out)
    model = mujoco.MjModel.from_xml_path(str(out))
    if model.njnt != 7:
        raise ValueError(f"{urdf_path}: expected the 7 arm joints, the model has {model.njnt}")
    return out


def main() -> None:
    """Command line: ``franka_sim_model.py OUT.xml [--urdf FR3.urdf]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--urdf", type=Path, default=None, help="default: franka_sim/models/fr3.urdf")
    args = parser.parse_args()
    urdf = args.urdf
    if urdf is None:
        import franka_sim

        urdf = Path(franka_sim.__file__).parent / "models" / "fr3.urdf"
    build(urdf, args.out)


if __name__ == "__main__":
    main()
