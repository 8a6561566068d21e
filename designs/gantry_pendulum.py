"""An XY gantry carrying a pole on a passive pivot whose axis is horizontal at 45°: both carriages
are coupled to the pole (n - 1 = 2 actuated joints), the minimum-norm generator (46) shares the
work between them.

``q = [x, y, θ]``: the x carriage (m), the y carriage riding on it (m), and the pole angle (rad)
from the upward vertical about the axis (1, -1, 0)/√2, so that the pole swings in the vertical
plane along (1, 1, 0). Dimensions are representative (our choice), SI units. Gravity along -z.

Run: ``python designs/gantry_pendulum.py [--out DIR]``.
"""

import math

from pjnn_sym import Link, Robot, design_main, make_design, rod_inertia

X_CARRIAGE_KG = 2.0  # our choice: the x carriage with the y rail
Y_CARRIAGE_KG = 1.5  # our choice: the y carriage
POLE_MASS_KG = 0.3  # our choice
POLE_LENGTH_M = 0.4  # our choice: a uniform rod, centre of mass at mid-length
GRAVITY_M_PER_S2 = 9.81

POLE_TARGET_RAD = "pi/30*sin(t)"  # as in the paper's example
PASSIVE_K1, PASSIVE_K2 = 64.0, 16.0  # (45): double pole at -8 1/s, as the cart-pendulum
LQR = dict(Q=[[1000.0, 0.0], [0.0, 1000.0]], M_d=[[1.0, 0.0], [0.0, 1.0]], t0=0.0, tf=22.0,
           step=0.005)  # (19): as the cart-pendulum, per carriage
# as the cart-pendulum: an outer loop holds the carriages near the plan, the generator's
# acceleration is bounded by what the drives can give, the weights adapt on deviations
OUTER_LOOP = dict(omega=1.3, zeta=1.0, max_lean=0.1, predict=True)
CONTROLLER = dict(dt=0.001, noise=[0.01, 0.01, 0.001], order=4, order_v=3, init="fit",
                  gamma=dict(K=1e6, L=1e6, T=1e6, G=1e6, v=1e4), sigma=1e-5, sigma_v=1e-3,
                  k_r=1.0, k2=3000.0, boundary=0.05, robust="sat", regressors="deviation",
                  outer_loop=OUTER_LOOP)
# belt drives of 20 N per carriage (our choice, as the cart's) on rails of 3 m
LIMITS = dict(effort=[20.0, 20.0], position=[(-1.5, 1.5), (-1.5, 1.5), None])
# the plan chooses the carriages' initial velocities (no drift)
PLAN = dict(q_bd=POLE_TARGET_RAD, k1=PASSIVE_K1, k2=PASSIVE_K2, dq0=[None, None, 0.0])


def gantry_robot() -> Robot:
    half = math.sqrt(0.5)
    return Robot("gantry_pendulum", (
        Link("x", "prismatic", axis=(1, 0, 0), mass=X_CARRIAGE_KG),
        Link("y", "prismatic", axis=(0, 1, 0), mass=Y_CARRIAGE_KG),
        Link("pole", "revolute", axis=(half, -half, 0), mass=POLE_MASS_KG,
             com=(0.0, 0.0, POLE_LENGTH_M / 2),
             inertia=rod_inertia(POLE_MASS_KG, POLE_LENGTH_M, along="z"), actuated=False)),
        gravity=(0.0, 0.0, -GRAVITY_M_PER_S2))


def design():
    return make_design("gantry_pendulum", gantry_robot(),
                       description="XY gantry with a pole on a passive diagonal pivot",
                       lqr=LQR, plan=PLAN, controller=CONTROLLER, limits=LIMITS,
                       envelope=dict(seed=1))  # the recipe was checked on seed 0


if __name__ == "__main__":
    design_main(design)
