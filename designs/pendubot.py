"""The Pendubot: two revolute links in a vertical plane, the elbow passive.

Parameters of the Pendubot of Fantoni, Lozano & Spong, "Energy based control of the Pendubot",
IEEE Trans. Automatic Control 45(4):725-729, 2000, given there in the lumped form of Block and
Spong (kg·m² for θ1..θ3, kg·m for θ4, θ5):

    M = [[θ1 + θ2 + 2θ3 cos q2, θ2 + θ3 cos q2], [θ2 + θ3 cos q2, θ2]]
    g = [θ4 g cos q1 + θ5 g cos(q1 + q2), θ5 g cos(q1 + q2)]

with ``q1`` the shoulder angle from the horizontal and ``q2`` the elbow angle relative to link 1.
A physical chain realising these values exactly: ``θ3/θ5 = l1`` fixes the upper-arm length;
link 2 is taken as a uniform rod (``θ5 = m2 L2/2``, ``θ2 = m2 L2²/3``); link 1's centre of mass
is put at mid-length (our choice: the lumped form does not fix it) and its inertia makes up
``θ1``. Motion in the x-y plane, gravity along -y, joint axes along z.

Run: ``python designs/pendubot.py [--out DIR]``.
"""

from pjnn_sym import Link, Robot, make_design, planar_inertia
from pjnn_sym.cli import design_main

THETA = (0.0308, 0.0106, 0.0095, 0.2086, 0.0630)  # Fantoni, Lozano & Spong (2000)
GRAVITY_M_PER_S2 = 9.81

THETA1, THETA2, THETA3, THETA4, THETA5 = THETA
UPPER_ARM_LENGTH_M = THETA3 / THETA5  # l1, forced by θ3 = m2 l1 lc2 and θ5 = m2 lc2
FOREARM_LENGTH_M = 3.0 * THETA2 / (2.0 * THETA5)  # L2 of a uniform rod
FOREARM_MASS_KG = 2.0 * THETA5 / FOREARM_LENGTH_M  # m2
FOREARM_COM_M = FOREARM_LENGTH_M / 2.0  # lc2
FOREARM_INERTIA_KG_M2 = FOREARM_MASS_KG * FOREARM_LENGTH_M ** 2 / 12.0  # I2
UPPER_ARM_COM_M = UPPER_ARM_LENGTH_M / 2.0  # lc1 (our choice)
UPPER_ARM_MASS_KG = (THETA4 - FOREARM_MASS_KG * UPPER_ARM_LENGTH_M) / UPPER_ARM_COM_M  # m1
UPPER_ARM_INERTIA_KG_M2 = (THETA1 - UPPER_ARM_MASS_KG * UPPER_ARM_COM_M ** 2
                           - FOREARM_MASS_KG * UPPER_ARM_LENGTH_M ** 2)  # I1


def pendubot_robot() -> Robot:
    shoulder = Link("shoulder", "revolute", axis=(0, 0, 1), mass=UPPER_ARM_MASS_KG,
                    com=(UPPER_ARM_COM_M, 0.0, 0.0),
                    inertia=planar_inertia(UPPER_ARM_INERTIA_KG_M2))
    elbow = Link("elbow", "revolute", axis=(0, 0, 1), mass=FOREARM_MASS_KG,
                 com=(FOREARM_COM_M, 0.0, 0.0), inertia=planar_inertia(FOREARM_INERTIA_KG_M2),
                 origin_xyz=(UPPER_ARM_LENGTH_M, 0.0, 0.0), actuated=False)
    return Robot("pendubot", (shoulder, elbow), gravity=(0.0, -GRAVITY_M_PER_S2, 0.0))


def design():
    return make_design("pendubot", pendubot_robot(),
                       description="Pendubot (Fantoni, Lozano & Spong 2000), elbow passive")


if __name__ == "__main__":
    design_main(design)
