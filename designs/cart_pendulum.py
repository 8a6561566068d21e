"""The paper's Section VI example: a cart on a rail carrying a pole on a passive pivot.

``q = [x, θ]``: cart position (m, positive right, +x) and pole angle (rad) from the upward
vertical, positive when the pole leans toward +x (Section VI conventions, docs/method.md
§2.10). The pole is a uniform rod of length 2l with its centre of mass at
``(x + l sin θ, l cos θ)``; the force ``F`` (N) acts on the cart. The plane of motion is x-z,
gravity along -z.

Run: ``python designs/cart_pendulum.py [--out DIR]``.
"""

import math

from pjnn_sym import Link, Robot, design_main, make_design, rod_inertia

CART_MASS_KG = 2.4  # paper Section VI
POLE_MASS_KG = 0.23  # paper Section VI
POLE_HALF_LENGTH_M = 0.18  # paper Section VI: 2l = 0.36 m
GRAVITY_M_PER_S2 = 9.81  # paper Section VI

POLE_TARGET_RAD = "pi/30*sin(t)"  # paper Section VI: θ tracks π/30 sin t
# (45): poles of the passive reference model at -8, -8 (1/s): k1 = 64 1/s², k2 = 16 1/s. Under
# the pole's noise the generator loop's stationary error is ≈ σ_θ̈ / sqrt(2 k1 k2); measured in the
# tracking study (mis-modelled plant, noise, 4 seeds): poles at -3 → 9.1e-3 rad RMS, -5 → 4.1e-3,
# -8 → 2.1e-3, -10 → 1.6e-3 rad, at the same peak force (≈ 4.3 N).
PASSIVE_K1, PASSIVE_K2 = 64.0, 16.0
# dq0 = [None, 0]: the plan chooses the cart's initial velocity (-1.01 m/s) so that the cart does
# not drift: the target needs a cart swinging ±1.06 m (from rest, it drifts at 1 m/s, 22 m by tf)
PLAN = dict(q_bd=POLE_TARGET_RAD, k1=PASSIVE_K1, k2=PASSIVE_K2, q0=[0.0, 0.0], dq0=[None, 0.0])
# (19): tracking weight on the cart (1/(m²·s)), acceleration weight (s³/m²). Q/M_d = 1000 makes
# the reference model follow the plan to ~1e-3 m at 1 rad/s (Q = 100 lags by ~1 %, which
# measured 3e-3 rad of pole error noise-free). The horizon covers the paper's run and the
# evaluation window [5, 18] s, with 4 s of margin before the gains fade at tf.
LQR = dict(Q=[[1000.0]], M_d=[[1.0]], t0=0.0, tf=22.0, step=0.005)
# the online controller: period 1 ms; noise gains of the tracking study: 0.01 N/√s on the cart,
# 0.001 N·m/√s on the pole; HONN orders 4 (gains, inputs θ, θ̇) and 3 (generator); weights
# fitted offline to the nominal ideal gains and v*. From zero weights these laws tracked poorly
# (6.8e-2 rad, at Γ = 1e6: their σ-leaks held the weights at zero, σΓ = 10 1/s; the paper's own
# laws, without that leak, are designs/cart_pendulum_paper.py; docs/adaptation.md).
# Regressors "deviation": K̂ multiplies [x - x_m, ẋ] and T̂ (r_m - K_d x_m) instead of q̄_a and r_m
# (the same force for the ideal gains); with the paper's regressors the cart's 20-40 m of travel
# drives (36) and, at 10x the design's noise on four unseen plants, 149 of 200 paths fell, with
# these 0 of 200 (docs/robustness.md).
# Gains from a sweep on the study's plant (2 paths each):
# The adaptation gains are the ones a real drive can run. On an ideal actuator Γ = 1e6 on (36)
# and Γ_v = 1e4 on (50) tracked best (6e-4 rad on the nominal plant); behind 30 ms of lag, the
# rig's friction and two periods of delay they fell. (50), linear in φ̃, is the loop the lag breaks:
# on the envelope's 26 points, 20 paths each, Γ_v = 1e4 fell within 13 s at 20 ms of lag, 3e3 fell
# at 20 ms, 1e3 stood at 20 ms (pole RMS p95 1.8e-2 rad) and fell at 30 ms, 1e2 stood at both;
# 30 and 1 as 1e2. Then, on the unseen plant U2 of docs/robustness.md at 2x noise and 30 ms,
# 30 paths each: Γ = 1e6 on (36) 27 of 60 failed, 1e4 none (RMS p95 2.4e-2 rad), 1e3 and 1e2 the
# same; k2 = 1000 or 300 instead of 3000 failed all 60. The adaptation off altogether (Γ = 1e-6)
# did better still there (1.35e-2 rad): docs/rig.md. σ = 1e-5: the leak σΓ is 0.1 1/s.
# k2 = 3000 on Bᵀ P_m e is a PD of about 47 N/m and 195 N·s/m on the matching error.
# The outer loop keeps the cart on its rail: the pole's target leans by
# λ = clip((-ω² δx - 2ζω δẋ_p)/g, ±0.1 rad), δ the cart's departure from the plan, δẋ_p its
# velocity plus the change the pole's settling under (45) will make (predict=True). Without it the
# cart's velocity is a random walk (pole noise is countered by cart accelerations): 17-30 m of
# travel on the study's plant. ω (1/s) trades pole RMS for travel; from a sweep (docs/rail.md):
# at the robustness noise on the unseen plant U2, ω = 0.8 without the prediction: 2.45e-2 rad,
# cart to 1.76 m; with it, ω = 1.0: 2.26e-2 rad, 1.73 m; 1.3: 2.65e-2 rad, 1.52 m. The
# certificate (pole 0.05 rad off at the start, encoders, one period of delay, 2x the design's
# noise, mass ±10 %, length ±5 %, 299 paths per point) chose 1.3: at 1.0 up to 8 of 299 paths
# left the 3 m rail (cart to +1.61 m); at 1.3 none (to +1.40 m), for 5 % more pole RMS.
# The rail supervisor (docs/rail.md, "The rail as a constraint") bounds that lean so the cart can
# stop inside ±1.45 m: braked by a lean of up to 0.4 rad after 0.5 s, it acts with less than
# 0.2 m of room. At 10x the design's noise on the four unseen plants of docs/robustness.md
# (40 paths each) it cut the failed paths from 35 to 4 of 160 on an ideal actuator and from 40 to
# 8 on this rig (3 of them a fallen pole; the LQR peer: 4 and 6), for little pole RMS on the
# certificate's envelope (p95 1.01e-2 rad with and without; 1.14e-2 against 1.10e-2 on the 60
# paths per point of docs/rig.md, seed 5). Leans of 0.3 rad with a band of 0.3 m cost 17 % there; leans
# of 0.5 rad let 8-9 of 160 poles fall behind the lag. Not 0 of 200 at 10x: docs/rail.md.
OUTER_LOOP = dict(omega=1.3, zeta=1.0, max_lean=0.1, predict=True,
                  rail=dict(max_lean=0.4, reaction=0.5, band=0.2, margin=0.05))
CONTROLLER = dict(dt=0.001, noise=[0.01, 0.001], order=4, order_v=3, init="fit",
                  gamma=dict(K=1e4, L=1e4, T=1e4, G=1e4, v=1e2), sigma=1e-5, sigma_v=1e-3,
                  k_r=1.0, k2=3000.0, boundary=0.05, robust="sat", regressors="deviation",
                  outer_loop=OUTER_LOOP)

# the cart's drive: a lab cart-pendulum's belt drive gives about 20 N (the adaptive
# controller: at most 20 N); the controller clips its command there, with anti-windup
# and a lab rail of 3 m, the cart centred at the plan's start (the pole has no limit)
LIMITS = dict(effort=[20.0], position=[(-1.5, 1.5), None])
# the rig's encoders: 0.1 mm per count on the cart (a belt-drive encoder), 4096 counts per turn on
# the pole (rad): the design step adds <name>_ctrl_step_q and chooses its velocity filter
SENSING = dict(resolution=[1e-4, 2.0 * math.pi / 4096])
# what the closed loop must meet (the certificate; the plants are the default box: the nominal
# robot, the 8 corners of cart mass ±10 %, pole mass ±10 % and pole length ±5 %, 4 random
# points inside; 1x and 2x the design's noise; the pole 0.05 rad off at the start; these
# encoders; and the rig below): no fall and the cart on its rail with P(fail) <= 0.01 at 95 %,
# and the 95 % upper bound of the pole RMS p95 over [5, 18] s <= 0.02 rad (measured 1.5e-2 at the
# worst point; on the ideal actuator of the last release the requirement was 0.01 at the sample
# p95: the lag costs it)
REQUIREMENTS = dict(rms=0.02, fall=0.01)
# the rig: a belt drive's current loop and motor, a first-order lag of 20 ms on the force (a lab
# drive is 5-20 ms); cart friction 1 N Coulomb and 1 N·s/m viscous (a linear bearing on a belt);
# two periods of measurement delay. Not 30 ms: its 20 s certificate passed there, but over 300 s
# behind 30 ms every one of 10 nominal paths fell between 119 and 129 s (the adapted weights
# drift; with the adaptation off, or with the LQR peer, all stood); behind 20 ms, 0 of 130 paths
# (the 13 plants, 2x noise) fell in 300 s (tests/test_continuous.py runs it).
# ω above was chosen on the certificate's seed-0 paths; the shipped certificate runs on seed 1,
# paths the choice never saw
ENVELOPE = dict(seed=1, lag=[0.02], coulomb=[1.0, 0.0], viscous=[1.0, 0.0], delay=2)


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
                       lqr=LQR, plan=PLAN, controller=CONTROLLER, limits=LIMITS,
                       sensing=SENSING, requirements=REQUIREMENTS, envelope=ENVELOPE)


if __name__ == "__main__":
    design_main(design)
