"""A three-link planar arm in a vertical plane, its wrist (third joint) passive.

Three uniform rods; angles measured as in the Pendubot: ``q1`` from the horizontal, ``q2`` and
``q3`` relative to the previous link. Motion in the x-y plane, gravity along -y, joint axes
along z. The dimensions and masses are those of a representative table-top research arm (our
choice, not from a publication): aluminium links of 0.40, 0.35 and 0.25 m.

Run: ``python designs/three_link_arm.py [--out DIR]``.
"""

from pjnn_sym import Link, Robot, make_design, rod_inertia
from pjnn_sym.cli import design_main

LENGTHS_M = (0.40, 0.35, 0.25)  # link lengths (our choice)
MASSES_KG = (1.20, 0.80, 0.35)  # link masses (our choice)
GRAVITY_M_PER_S2 = 9.81
NAMES = ("shoulder", "elbow", "wrist")


def three_link_robot() -> Robot:
    links = []
    for i, (name, length, mass) in enumerate(zip(NAMES, LENGTHS_M, MASSES_KG)):
        links.append(Link(name, "revolute", axis=(0, 0, 1), mass=mass,
                          com=(length / 2.0, 0.0, 0.0),
                          inertia=rod_inertia(mass, length, along="x"),
                          origin_xyz=(LENGTHS_M[i - 1] if i else 0.0, 0.0, 0.0),
                          actuated=i < len(NAMES) - 1))
    return Robot("three_link_arm", tuple(links), gravity=(0.0, -GRAVITY_M_PER_S2, 0.0))


def design():
    return make_design("three_link_arm", three_link_robot(),
                       description="three-link planar arm, wrist passive")


if __name__ == "__main__":
    design_main(design)
