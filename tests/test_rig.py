"""The rig the certificate runs on (pjnn_sym.rig), the envelope's box over links, and the
distribution-free bound of the RMS percentile."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pjnn_sym import ValidationError
from pjnn_sym.requirements import (_corner_signs, box_parameters, corners, make_envelope,
                                   quantile_upper_bound)
from pjnn_sym.rig import make_rig
from pjnn_sym.urdf import chain_from_urdf_string

NAME = "cart_pendulum"


def test_rig_defaults_and_validation(designs):
    robot = designs[NAME].robot
    rig = make_rig(robot, {})
    assert rig.lag == (0.0,) and rig.viscous == (0.0, 0.0) and rig.coulomb == (0.0, 0.0)
    assert rig.delay == 1 and rig.jitter == 0.0
    for options, field in ((dict(lag=[-0.01]), "envelope.lag"), (dict(lag=[0.01, 0.02]), "envelope.lag"),
                           (dict(lag=[2.0]), "envelope.lag"), (dict(viscous=[1.0]), "envelope.viscous"),
                           (dict(coulomb=[-1.0, 0.0]), "envelope.coulomb"),
                           (dict(delay=40), "envelope.delay"), (dict(delay=1.5), "envelope.delay"),
                           (dict(jitter=0.5), "envelope.jitter"), (dict(jitter=-0.1), "envelope.jitter")):
        with pytest.raises(ValidationError) as info:
            make_envelope(robot, options)
        assert info.value.field == field, (options, info.value.field)


def test_the_shipped_cart_is_certified_on_a_real_rig(designs):
    """20 ms of actuator lag, 1 N Coulomb and 1 N·s/m viscous cart friction, two periods of
    delay, at 1x and 2x the design's noise (30 ms passed the 20 s certificate but falls after
    two minutes: tests/test_continuous.py)."""
    env = designs[NAME].envelope
    assert env.rig.lag == (0.02,) and env.rig.coulomb[0] == 1.0 and env.rig.viscous[0] == 1.0
    assert env.rig.delay == 2 and env.noise_scale == (1.0, 2.0)


def test_the_default_box_varies_every_link_independently(designs):
    """Cart-pendulum: cart mass, pole mass, pole length (the cart is prismatic: no length); the
    8 corners, each parameter at both ends in half of them, and 4 interior points inside."""
    robot = designs[NAME].robot
    assert box_parameters(robot) == ["cart.mass", "pole.mass", "pole.length"]
    specs, box = corners(robot)
    assert len(specs) == 1 + 8 + 4 and specs[0] == "nominal"
    assert "cart.length" not in ",".join(specs)
    values = np.array([[float(part.split("=")[1].rstrip("%")) for part in spec.split(",")]
                       for spec in specs[1:9]])
    assert sorted(map(tuple, np.sign(values))) == sorted(
        (a, b, c) for a in (-1, 1) for b in (-1, 1) for c in (-1, 1))
    assert np.array_equal(np.abs(values), np.tile([10.0, 10.0, 5.0], (8, 1)))
    inside = np.array([[float(part.split("=")[1].rstrip("%")) for part in spec.split(",")]
                       for spec in specs[9:]])
    assert np.all(np.abs(inside) <= [10.0, 10.0, 5.0]) and len({tuple(r) for r in inside}) == 4
    assert "every corner" in box and "4 random interior points" in box
    assert make_envelope(robot, {}).mismatch == specs


@pytest.mark.parametrize("k", [5, 6, 7, 8])
def test_the_fraction_beyond_four_parameters_is_resolution_iv(k):
    """16 runs: every column balanced, every pair of main effects orthogonal and every main
    effect orthogonal to every two-parameter interaction (resolution IV)."""
    signs = _corner_signs(k)
    assert signs.shape == (16, k) and np.all(signs.sum(axis=0) == 0)
    assert np.array_equal(signs.T @ signs, 16 * np.eye(k))
    for a in range(k):
        for b in range(k):
            for c in range(b + 1, k):
                if a not in (b, c):
                    assert (signs[:, a] * signs[:, b] * signs[:, c]).sum() == 0, (a, b, c)


def test_three_link_arm_box_is_a_fraction(designs):
    robot = designs["three_link_arm"].robot
    specs, box = corners(robot)
    assert len(box_parameters(robot)) == 6 and len(specs) == 1 + 16 + 4
    assert "resolution-IV" in box


def test_quantile_bound_covers_the_percentile():
    """The order-statistic bound of the 95th percentile holds with at least 95 % probability
    (2000 samples of 299 standard exponentials: the true p95 is ln 20), is the 291st of 299
    values, and needs at least 59 values."""
    rng = np.random.default_rng(0)
    truth = math.log(20.0)
    hits = 0
    for _ in range(2000):
        bound, rank = quantile_upper_bound(rng.exponential(size=299))
        hits += bound >= truth
    from scipy.stats import binom
    # the smallest rank r with P(Binomial(299, 0.95) <= r - 1) >= 0.95: 291
    assert rank == 291 and binom.cdf(289, 299, 0.95) < 0.95 <= binom.cdf(290, 299, 0.95)
    assert hits / 2000 >= 0.94, hits  # measured 0.966
    assert quantile_upper_bound(np.ones(58))[0] == math.inf
    assert quantile_upper_bound(np.arange(59.0)) == (58.0, 59)
    values = np.linspace(0.0, 1.0, 299)
    values[-1] = np.inf  # a fallen path: the bound sees it, as it should
    assert quantile_upper_bound(values)[0] == pytest.approx(values[290])


URDF = """<robot name="cp">
  <link name="base"/>
  <link name="cart"><inertial><mass value="2.0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <link name="pole"><inertial><origin xyz="0 0 0.2"/><mass value="0.2"/>
    <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.0001"/></inertial></link>
  <joint name="x" type="prismatic"><parent link="base"/><child link="cart"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="20" velocity="2"/>{dynamics}</joint>
  <joint name="theta" type="continuous"><parent link="cart"/><child link="pole"/><axis xyz="0 1 0"/></joint>
</robot>"""


def test_urdf_dynamics_become_the_links_friction():
    chain = chain_from_urdf_string(URDF.format(dynamics='<dynamics damping="0.7" friction="1.5"/>'),
                            passive="theta")
    cart, pole = chain.robot.links
    assert (cart.damping, cart.friction) == (0.7, 1.5) and (pole.damping, pole.friction) == (0, 0)
    assert chain.without_dynamics == ("theta",)
    summary = chain.summary()
    assert "`x` damping 0.7, friction 1.5" in summary and "no `<dynamics>`" in summary
    rig = make_rig(chain.robot, {})
    assert rig.viscous == (0.7, 0.0) and rig.coulomb == (1.5, 0.0)
    with pytest.raises(ValidationError, match=r"damping: -0\.1 N s/m or N m s/rad is negative"):
        chain_from_urdf_string(URDF.format(dynamics='<dynamics damping="-0.1"/>'), passive="theta")


def test_the_committed_cart_certificate_records_its_rig_and_margins():
    """The shipped certificate ran on the rig it names, passed the RMS requirement on the
    bound (not the sample p95) at every point, and measured margins beyond the rig: more lag
    and more delay than certified still stand on the nominal plant."""
    import json

    from conftest import ROOT

    cert = json.loads((ROOT / "generated" / NAME / "manifest.json").read_text())["certificate"]
    assert cert["passed"] and cert["envelope"]["rig"]["lag"] == [0.02]
    assert cert["envelope"]["rig"]["delay_periods"] == 2 and "cart lag 20 ms" in cert["rig"]
    assert len(cert["points"]) == 26 and cert["paths"] == 26 * 299
    for point in cert["points"]:
        assert point["fell"] == 0 and point["left_limits"] == 0
        assert point["rms_p95"] <= point["rms_p95_bound"] <= cert["requirements"]["rms"]
    margins = cert["margins"]
    assert margins["lag_s"] > 0.02 and margins["delay_periods"] > 2, margins


def test_a_stiff_coulomb_friction_is_refused(builds):
    """100 N of Coulomb friction on the cart makes the plant's explicit step unstable near rest
    (dt τ_c (M⁻¹)_jj / v_s = 40.7 > 2): refused, naming the joint and the largest it takes
    (4.91 N)."""
    import dataclasses

    from pjnn_sym.campaign import CampaignSpec, setup

    b = builds[NAME]
    rig = make_rig(b.design.robot, dict(coulomb=[100.0, 0.0]))
    with pytest.raises(ValidationError, match=r"envelope\.coulomb\[0\] \(cart\): 100 makes the "
                                              r"plant's step unstable near rest .* up to 4\.91"):
        setup(b, CampaignSpec(paths=1, rig=rig))
    assert setup(b, CampaignSpec(paths=1, rig=dataclasses.replace(rig, coulomb=(4.0, 0.0))))


def test_an_rms_requirement_needs_59_paths_per_point(designs):
    from pjnn_sym import make_design
    d = designs[NAME]
    with pytest.raises(ValidationError, match=r"envelope\.paths: 30 paths per point cannot bound "
                                              r"the 95th percentile"):
        make_design("few", d.robot, lqr=dict(Q=[[1000.0]], M_d=[[1.0]], t0=0.0, tf=22.0,
                                             step=0.005),
                    plan=dict(q_bd="pi/30*sin(t)", k1=64.0, k2=16.0, dq0=[None, 0.0]),
                    controller=dict(dt=0.001, noise=[0.01, 0.001]),
                    requirements=dict(fall=0.1, rms=0.01), envelope=dict(paths=30))
