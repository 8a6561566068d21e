"""A three-link planar arm in a vertical plane, its wrist (third joint) passive.

Three uniform rods; angles measured as in the Pendubot: ``q1`` from the horizontal, ``q2`` and
``q3`` relative to the previous link. Motion in the x-y plane, gravity along -y, joint axes
along z. The dimensions and masses are those of a representative table-top research arm (our
choice, not from a publication): aluminium links of 0.40, 0.35 and 0.25 m.

The full design holds the links *hanging*: the elbow at 0.5 rad by a posture, the shoulder free,
link 2 vertical downwards, and the passive wrist tracking π/30 sin t about 0 (link 3 hanging).
Upright, no bounded plan exists: with the elbow held, the plan's characteristic polynomial
``S λ⁴ + a1² kd λ³ + (a1² kp - G(a1 + a2)) λ² - G a1 kd λ - G a1 kp`` (``a1 = M_31``,
``a2 = M_32``, ``S = a1² + a2²``, ``G = m3 g lc3``) has a negative constant term for every
``kp > 0``, so a real root is positive. Measured over kp in [0.1, 1e4] and kd in [0.1, 300], the
fastest mode never went below +3.27 1/s (elbow held) or +3.57 1/s (shoulder held), and the
plan's shoulder went from 1.57 to 5.45 rad within 2 s. Hanging (``G → -G``), Routh–Hurwitz
gives stability for ``a1 > a2 > 0``.

Run: ``python designs/three_link_arm.py [--out DIR]``.
"""

import math

from pjnn_sym import Link, Robot, design_main, make_design, rod_inertia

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


HOME_SHOULDER_RAD, HOME_ELBOW_RAD = -math.pi / 2 - 0.5, 0.5  # link 2 vertical, downwards
POLE_TARGET_RAD = "pi/30*sin(t)"  # the wrist, relative to link 2
LQR = dict(Q=[[1000.0, 0.0], [0.0, 1000.0]], M_d=[[1.0, 0.0], [0.0, 1.0]], t0=0.0, tf=22.0,
           step=0.005)  # (19), as the cart-pendulum, per joint
# the posture holds the elbow (a posture holds one of the two joints here: the null space of
# M_ba is one-dimensional); kp = 16 1/s², kd = 4 1/s make the plan's slowest mode -0.50 1/s
# (the rail arm's kp = 100, kd = 20: -0.03 1/s)
PLAN = dict(q_bd=POLE_TARGET_RAD, k1=64.0, k2=16.0, q0=[HOME_SHOULDER_RAD, HOME_ELBOW_RAD, 0.0],
            posture=dict(home=[None, HOME_ELBOW_RAD], kp=16.0, kd=4.0))
# HONN of order 2 (28 neurons; held-out fits 2.8 % and 1.9 %), slow adaptation: Γ = 1e3 lowered
# the RMS to 3-5e-3 rad but 19 of 299 paths fell at 2x noise on a -10 % mass corner
CONTROLLER = dict(dt=0.001, noise=[0.005, 0.002, 0.001], order=2, order_v=2, init="fit",
                  gamma=dict(K=10.0, L=10.0, T=10.0, G=10.0, v=10.0), sigma=1e-5, sigma_v=1e-3,
                  k_r=1.0, k2=15.0, boundary=0.05, robust="sat")
# drives of 15 and 6 N·m (the static loads with the arm horizontal: 9.9 and 3.0 N·m; our choice)
LIMITS = dict(effort=[15.0, 6.0], position=[(-2.5, 2.5), (-2.5, 2.5), None])


def design():
    return make_design("three_link_arm", three_link_robot(),
                       description="three-link planar arm, wrist passive, hanging",
                       lqr=LQR, plan=PLAN, controller=CONTROLLER, limits=LIMITS)


if __name__ == "__main__":
    design_main(design)
