"""The paper's own configuration of the Section VI cart-pendulum: zero initial weights, no
offline fit, the laws (36) as printed (with the documented corrections only, and no leak) and
(50) with the smallest leak σ_v that keeps its weights bounded.

The robot, target, reference design and robust term are those of ``cart_pendulum.py``, and so
are three deviations from the paper that both designs share: the drift-free plan, the outer loop
that keeps the cart on its 3 m rail, and the bound of the generator's acceleration by what the
20 N drive gives (docs/rail.md). Only the adaptation differs.

Run: ``python designs/cart_pendulum_paper.py [--out DIR]``.
"""

from cart_pendulum import CONTROLLER, ENVELOPE, LIMITS, LQR, PLAN, SENSING, cart_pendulum_robot

from pjnn_sym import design_main, make_design

# the paper states no initial weights ("each bounded initial condition"): zero, no fit. (36) has
# no σ term in the paper and its own regressors q̄_a, r_m; (50)'s σ is the smallest that keeps W_v
# bounded. Γ = 1e5 in (36): at the shipped design's 1e6, 3 of 40 study paths fell at 18-19 s, with
# the cart at ~40 m feeding (36); at 1e5, 0 of 40 and 0 of 80 on four unseen plants
# (docs/adaptation.md)
PAPER_CONTROLLER = dict(CONTROLLER, init="zero", sigma=0.0, sigma_v=1e-6, regressors="state",
                        gamma=dict(K=1e5, L=1e5, T=1e5, G=1e5, v=1e4))


def design():
    return make_design("cart_pendulum_paper", cart_pendulum_robot(),
                       description="cart-pendulum of the paper's Section VI, the paper's laws "
                                   "from zero weights",
                       lqr=LQR, plan=PLAN, controller=PAPER_CONTROLLER, limits=LIMITS,
                       sensing=SENSING, envelope=ENVELOPE)


if __name__ == "__main__":
    # shipped to compare with the paper, not to deploy: written even where its certificate
    # fails (its API then refuses to build unless CART_PENDULUM_PAPER_ACCEPT_UNCERTIFIED)
    design_main(design, allow_uncertified=True)
