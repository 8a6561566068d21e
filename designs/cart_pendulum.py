"""The paper's Section VI example: a cart on a rail carrying a pole on a passive pivot.

``q = [x, θ]``: cart position (m, positive right, +x) and pole angle (rad) from the upward
vertical, positive when the pole leans toward +x (ERRATA, conventions of Section VI). The pole
is a uniform rod of length 2l with its centre of mass at ``(x + l sin θ, l cos θ)``; the force
``F`` (N) acts on the cart. The plane of motion is x-z, gravity along -z.

Run: ``python designs/cart_pendulum.py [--out DIR]``.
"""

from pjnn_sym import Link, Robot, make_design, rod_inertia
from pjnn_sym.cli import design_main

CART_MASS_KG = 2.4  # paper Section VI
POLE_MASS_KG = 0.23  # paper Section VI
POLE_HALF_LENGTH_M = 0.18  # paper Section VI: 2l = 0.36 m
GRAVITY_M_PER_S2 = 9.81  # paper Section VI

POLE_TARGET_RAD = "pi/30*sin(t)"  # paper Section VI: θ tracks π/30 sin t
# (45): poles of the passive reference model at -3, -3 (rad/s): k1 = 9 1/s², k2 = 6 1/s
PASSIVE_K1, PASSIVE_K2 = 9.0, 6.0
# (19): tracking weight on the cart (1/m²·s), acceleration weight (s⁴/m²); the horizon covers the
# paper's run and the evaluation window [5, 18] s, with 4 s of margin before the gains fade at tf
LQR = dict(Q=[[100.0]], M_d=[[1.0]], t0=0.0, tf=22.0, step=0.005)


def cart_pendulum_robot(cart_mass: float = CART_MASS_KG, pole_mass: float = POLE_MASS_KG,
                        half_length: float = POLE_HALF_LENGTH_M) -> Robot:
    """The cart-pendulum; the arguments allow mis-modelled plants around the nominal."""
    cart = Link("cart", "prismatic", axis=(1, 0, 0), mass=cart_mass)
    pole = Link("pole", "revolute", axis=(0, 1, 0), mass=pole_mass,
                com=(0.0, 0.0, half_length),
                inertia=rod_inertia(pole_mass, 2.0 * half_length, along="z"),  # m (2l)²/12
                actuated=False)
    return Robot("cart_pendulum", (cart, pole), gravity=(0.0, 0.0, -GRAVITY_M_PER_S2))


def design():
    return make_design("cart_pendulum", cart_pendulum_robot(),
                       description="cart-pendulum of the paper's Section VI, pole pivot passive",
                       lqr=LQR, plan=dict(q_bd=POLE_TARGET_RAD, k1=PASSIVE_K1, k2=PASSIVE_K2,
                                          q0=[0.0, 0.0], dq0=[0.0, 0.0]))


if __name__ == "__main__":
    design_main(design)
