"""A two-link arm on a linear rail carrying a pole on a passive pivot at its flange, imported
from ``designs/urdf/rail_arm.urdf`` (docs/urdf.md): n = 4 joints, q = [rail, shoulder, elbow, pole].

The rail (m) carries the shoulder; shoulder and elbow (rad) turn about y, so the arm and the pole
move in the x-z plane; the pole angle (rad) is measured from the forearm. At the home posture
(shoulder 0.6 rad, elbow -0.6 rad) the forearm is vertical, so the pole's 0 is upright. Gravity
-9.81 m/s² along z (the URDF's base frame). Dimensions are representative (our choice, in the
URDF's comments).

Three actuated joints share the work of (46): the posture keeps shoulder and elbow at home in the
null space of M_ba and leaves the rail free, as the cart of the paper's example. Without it the
minimum-norm v* folds the arm within 4 s (measured: the shoulder goes from 0.6 to 2.1 rad). The
plan chooses the rail's initial velocity (dq0 None) so that the rail does not drift: started at
rest, it drifted 7.45 m per period of the target, which no periodic continuation can follow.

Run: ``python designs/rail_arm.py [--out DIR]``.
"""

from pathlib import Path

from pjnn_sym import design_main, make_design
from pjnn_sym.urdf import chain_from_urdf

URDF = Path(__file__).resolve().parent / "urdf" / "rail_arm.urdf"
HOME_SHOULDER_RAD, HOME_ELBOW_RAD = 0.6, -0.6  # forearm vertical: the pole's 0 is upright

POLE_TARGET_RAD = "pi/30*sin(t)"  # as in the paper's example
PASSIVE_K1, PASSIVE_K2 = 64.0, 16.0  # (45): double pole at -8 1/s, as the cart-pendulum
# posture in the null space of M_ba: kp = 100 1/s², kd = 20 1/s (a double pole at -10 1/s);
# kp = 4 let the arm fold, kp = 25 held it to ±0.06 rad, kp = 100 to ±0.01 rad over the plan
POSTURE = dict(home=[None, HOME_SHOULDER_RAD, HOME_ELBOW_RAD], kp=100.0, kd=20.0)
LQR = dict(Q=[[1000.0, 0.0, 0.0], [0.0, 1000.0, 0.0], [0.0, 0.0, 1000.0]],
           M_d=[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], t0=0.0, tf=22.0,
           step=0.005)  # (19): as the cart-pendulum, per joint
# noise per joint scaled to the inertia it drives (N/√s on the rail, N·m/√s on the joints; the
# cart's 0.01 on the elbow's 0.02 kg·m² shook the model-based peer to 3e-2 rad RMS).
# k2 = 15: the matching-error loop's fastest mode (the elbow's) is about 10 k2 1/s; the dt check
# rejects k2 = 20 (206 1/s, dt·|λ| > 0.2).
# HONN order 4 on the six inputs the gains depend on (order 3 fits them to 3 %, order 4 to
# 0.13 %). Γ = 10: on this arm, adaptation does not improve on the fitted weights (2 seeds each:
# Γ = 1e-6 2.5e-3 rad RMS, 10 2.5e-3, 100 3.1e-3, 1e3 and above fall within 5 s), see docs/guide.md.
# The outer loop (as the cart's, docs/rail.md) holds the arm near the plan: without it the rail
# drifted 35 m in 10 s, and the certificate's long run found it off its ±50 m by 30 s and
# diverging on the nominal plant; with ω = 0.5 1/s the same 10 paths keep the rail within ±1.5 m
# to 120 s.
CONTROLLER = dict(dt=0.001, noise=[0.01, 0.002, 0.001, 0.001], order=4, order_v=3, init="fit",
                  gamma=dict(K=10.0, L=10.0, T=10.0, G=10.0, v=10.0), sigma=1e-5,
                  sigma_v=1e-3, k_r=1.0, k2=15.0, boundary=0.05, robust="sat",
                  outer_loop=dict(omega=0.5, zeta=1.0, max_lean=0.1, predict=True))

# the certificate: one period of this controller costs about 60 µs (its HONN of order 4 on six
# inputs updates 10^4 weights), so the default envelope (299 paths x 10 points x 20 s) would take
# an hour; certified instead on 59 paths per point over 10 s, which bounds the failure
# probability by 0.05 (not 0.01) at 95 %; the long run (120 s) has one path per point, not ten
# (ten would add 25 minutes)
REQUIREMENTS = dict(fall=0.05, horizon=10.0, long_paths=1)


def design():
    chain = chain_from_urdf(URDF, passive="pole", name="rail_arm")
    return make_design("rail_arm", chain.robot,
                       description="two-link arm on a rail with a pole on a passive pivot (URDF)",
                       lqr=LQR, plan=dict(q_bd=POLE_TARGET_RAD, k1=PASSIVE_K1, k2=PASSIVE_K2,
                                          q0=[0.0, HOME_SHOULDER_RAD, HOME_ELBOW_RAD, 0.0],
                                          dq0=[None, 0.0, 0.0, 0.0], posture=POSTURE),
                       controller=CONTROLLER, source=chain.summary(),
                       limits=chain.limits,  # the URDF's <limit>: travel and actuator efforts
                       requirements=REQUIREMENTS)


if __name__ == "__main__":
    design_main(design)
