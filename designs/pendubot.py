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

The full design holds the forearm *hanging*: the shoulder starts at -π/2 and the passive elbow
tracks π/30 sin t about 0. With one actuated joint ``v*`` of (46) is unique, and the plan's
shoulder then obeys the zero dynamics ``M_ba q̈1 = -(M_b q̈2 + h_b + g_b)`` with ``g_b`` through
``cos(q1 + q2)``. Linearised with the forearm upright (q1 = π/2) their eigenvalues are
±5.55 1/s: measured from rest, the plan's shoulder reached 2.4 rad at 1 s and 146 rad at 20 s;
choosing the initial velocity (``dq0 = [None, 0]``) still let it reach 6.8 rad within 2 s. With
the forearm hanging they are ±5.55j, an undamped centre: the plan's shoulder stays within
[-1.68, -1.46] rad over 22 s. So no bounded plan holds this forearm upright; hanging, it
certifies.

Run: ``python designs/pendubot.py [--out DIR]``.
"""

import math

from pjnn_sym import Link, Robot, design_main, make_design, planar_inertia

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


POLE_TARGET_RAD = "pi/30*sin(t)"  # the elbow, relative to the upper arm (as the paper's pole)
PASSIVE_K1, PASSIVE_K2 = 64.0, 16.0  # (45): a double pole at -8 1/s, as the cart-pendulum
LQR = dict(Q=[[1000.0]], M_d=[[1.0]], t0=0.0, tf=22.0, step=0.005)  # (19), as the cart-pendulum
# the upper arm hanging (-π/2 from the horizontal); the plan chooses the shoulder's initial
# velocity (-0.057 rad/s: the free oscillation's span 0.22 rad instead of 0.23)
PLAN = dict(q_bd=POLE_TARGET_RAD, k1=PASSIVE_K1, k2=PASSIVE_K2, q0=[-math.pi / 2, 0.0],
            dq0=[None, 0.0])
# HONN of order 2 (15 neurons: the held-out fits are 2.8 % for the gains, 1.8 % for v*), slow
# adaptation as the rail arm's; noise gains scaled to the small inertias (N·m/√s)
# The outer loop (as the cart's, docs/rail.md) holds the shoulder near the plan: without it the
# certificate's long run found the shoulder's swing growing after the 20 s paths end (at the
# +10 % mass, +5 % length corner all 10 paths fell by 55 s, the adaptation off as well); with
# ω = 0.5 1/s the same paths keep the shoulder within -1.72 … -1.44 rad to 120 s.
CONTROLLER = dict(dt=0.001, noise=[0.002, 0.001], order=2, order_v=2, init="fit",
                  gamma=dict(K=10.0, L=10.0, T=10.0, G=10.0, v=10.0), sigma=1e-5, sigma_v=1e-3,
                  k_r=1.0, k2=15.0, boundary=0.05, robust="sat",
                  outer_loop=dict(omega=0.5, zeta=1.0, max_lean=0.1, predict=True))
# a 3 N·m shoulder drive (the arm's largest static load is 2.66 N·m; our choice), and the
# shoulder kept below the horizontal
LIMITS = dict(effort=[3.0], position=[(-3.0, -0.1), None])


def design():
    return make_design("pendubot", pendubot_robot(),
                       description="Pendubot (Fantoni, Lozano & Spong 2000), elbow passive, "
                                   "forearm hanging",
                       lqr=LQR, plan=PLAN, controller=CONTROLLER, limits=LIMITS)


if __name__ == "__main__":
    design_main(design)
