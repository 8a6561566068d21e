"""The peers of benchmarks/run.py, on the same robots: sympy's ``LagrangesMethod`` and
Pinocchio's C++ ``aba`` on the planar n-link chains of :func:`pjnn_sym.examples.planar_chain`,
and a numpy Euler–Maruyama closed loop of the cart-pendulum.

The chain: ``n`` uniform rods of :data:`~pjnn_sym.examples.ROD_MASS_KG` (1 kg) and
:data:`~pjnn_sym.examples.ROD_LENGTH_M` (0.5 m) (centre of mass at mid-length, ``m L²/12`` about
the axes normal to the rod) hanging on parallel revolute ``y`` axes, joint ``i`` at the tip of
rod ``i - 1``; gravity ``-9.81 z``; the last joint passive. The sympy script and the C++
harness below build it from the same constants.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np

from pjnn_sym.examples import ROD_LENGTH_M, ROD_MASS_KG
from pjnn_sym.numpy_reference import NumpyController

SYMPY_SCRIPT = textwrap.dedent("""
    import gc, sys, time
    import sympy as sp
    from sympy.physics.mechanics import (LagrangesMethod, Lagrangian, Point, ReferenceFrame,
                                         RigidBody, dynamicsymbols, inertia)
    n = int(sys.argv[1])
    gc.collect()
    gc.disable()  # as the pjnn_sym side is timed (and timeit)
    start = time.process_time()
    q = dynamicsymbols(f"q0:{{n}}")
    N = ReferenceFrame("N")
    origin = Point("O")
    origin.set_vel(N, 0)
    frame, joint, bodies = N, origin, []
    m, L, g = {mass}, {length}, 9.81
    for i in range(n):
        child = frame.orientnew(f"F{{i}}", "Axis", [q[i], frame.y])
        pivot = joint.locatenew(f"P{{i}}", (L if i else 0) * frame.z)
        pivot.v2pt_theory(joint, N, frame)
        com = pivot.locatenew(f"C{{i}}", L / 2 * child.z)
        com.v2pt_theory(pivot, N, child)
        I = m * L ** 2 / 12
        body = RigidBody(f"B{{i}}", com, child, m, (inertia(child, I, I, 0), com))
        body.potential_energy = m * g * com.pos_from(origin).dot(N.z)
        bodies.append(body)
        frame, joint = child, pivot
    method = LagrangesMethod(Lagrangian(N, *bodies), q)
    method.form_lagranges_equations()
    M, forcing = method.mass_matrix, method.forcing
    print(time.process_time() - start)
""").format(mass=ROD_MASS_KG, length=ROD_LENGTH_M)


def sympy_lagrange_seconds(n: int, timeout: float) -> float | None:
    """Seconds for sympy to form the Lagrange equations (``M`` and the forcing) of the chain, in
    a fresh interpreter; ``None`` past ``timeout``."""
    try:
        out = subprocess.run([sys.executable, "-c", SYMPY_SCRIPT, str(n)], capture_output=True,
                             text=True, timeout=timeout, check=True)
    except subprocess.TimeoutExpired:
        return None
    return float(out.stdout.strip().splitlines()[-1])


PINOCCHIO_ABA = r"""
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>
// pinocchio::aba on the benchmark chain, timed like the C harnesses (256 input sets, warm-up)
int main(int argc, char** argv) {
  int n = std::atoi(argv[1]);
  long calls = std::atol(argv[2]);
  pinocchio::Model model;
  pinocchio::JointIndex parent = 0;
  for (int i = 0; i < n; ++i) {
    pinocchio::SE3 placement(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, i ? LENGTH : 0));
    parent = model.addJoint(parent, pinocchio::JointModelRY(), placement, "j" + std::to_string(i));
    Eigen::Matrix3d I = Eigen::Vector3d(MASS * LENGTH * LENGTH / 12, MASS * LENGTH * LENGTH / 12,
                                        0).asDiagonal();
    model.appendBodyToJoint(parent, pinocchio::Inertia(MASS, Eigen::Vector3d(0, 0, LENGTH / 2), I));
  }
  pinocchio::Data data(model);
  const int K = 256;
  std::vector<Eigen::VectorXd> q(K), v(K), tau(K);
  unsigned long long s = 88172645463325252ULL;
  auto uniform = [&]() { s ^= s << 13; s ^= s >> 7; s ^= s << 17;
                         return (double)(s >> 11) / 9007199254740992.0 * 2 - 1; };
  for (int k = 0; k < K; ++k) {
    q[k].resize(n); v[k].resize(n); tau[k].resize(n);
    for (int i = 0; i < n; ++i) { q[k][i] = 3 * uniform(); v[k][i] = uniform(); tau[k][i] = uniform(); }
  }
  double sum = 0;
  std::chrono::steady_clock::time_point t0;
  for (int pass = 0; pass < 2; ++pass) {
    if (pass == 1) t0 = std::chrono::steady_clock::now();
    for (long c = 0; c < calls; ++c) {
      int k = c & (K - 1);
      pinocchio::aba(model, data, q[k], v[k], tau[k]);
      sum += data.ddq[0];
    }
  }
  double ns = std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count();
  std::printf("%.4f %.17g\n", ns / calls, sum);
}
"""


def pinocchio_harness(folder: Path) -> Path | None:
    """Compile the Pinocchio ``aba`` harness against the ``pin`` wheel's headers and library
    (Eigen from ``cmeel-eigen``); cached in ``folder``. ``None`` if Pinocchio is not installed
    or the build fails (the table then says so)."""
    try:
        import pinocchio
    except ImportError:
        return None
    prefix = Path(sys.prefix) / "lib" / f"python{sys.version_info[0]}.{sys.version_info[1]}" \
        / "site-packages" / "cmeel.prefix"
    exe = folder / f"pinocchio_aba_{pinocchio.__version__}"
    if exe.is_file():
        return exe
    folder.mkdir(parents=True, exist_ok=True)
    source = folder / "pinocchio_aba.cpp"
    source.write_text(PINOCCHIO_ABA)
    command = ["g++", "-std=c++17", "-O2", "-DNDEBUG", f"-DMASS={ROD_MASS_KG}",
               f"-DLENGTH={ROD_LENGTH_M}", "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
               "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
               f"-I{prefix / 'include'}", f"-I{prefix / 'include' / 'eigen3'}", str(source),
               "-o", str(exe), f"-L{prefix / 'lib'}", "-lpinocchio_default",
               f"-Wl,-rpath,{prefix / 'lib'}"]
    result = subprocess.run(command, capture_output=True, text=True)
    return exe if result.returncode == 0 else None


def cart_numpy_loop(b, steps: int, seed: int) -> float:
    """Seconds for ``steps`` periods of the cart-pendulum's closed loop written with numpy: the
    HONN controller period of :mod:`pjnn_sym.numpy_reference` and an Euler–Maruyama step of
    the closed-form model (53), with ``dW`` drawn by numpy every step."""
    controller = NumpyController(b)
    robot = b.design.robot
    cart, pole = robot.links
    m_c, m_p, l = cart.mass, pole.mass, pole.com[2]
    inertia_p = pole.inertia[1][1] + m_p * l * l  # about the pivot axis y
    grav = -robot.gravity[2]
    sigma = np.asarray(b.design.controller.noise)
    dt = b.design.controller.dt
    rng = np.random.default_rng(seed)
    xc = b.controller.xc0.copy()
    x = np.concatenate([b.plan.q0, b.plan.dq0])  # on the plan, as xc0
    start = time.perf_counter()
    for k in range(steps):
        t = k * dt
        xc, tau = controller.step(xc, x, t)
        theta, dtheta = x[1], x[3]
        M = np.array([[m_c + m_p, m_p * l * np.cos(theta)], [m_p * l * np.cos(theta), inertia_p]])
        h = np.array([-m_p * l * np.sin(theta) * dtheta ** 2, -m_p * grav * l * np.sin(theta)])
        dW = rng.normal(0.0, np.sqrt(dt), 2)
        dq_next = x[2:] + np.linalg.solve(M, dt * (np.array([tau, 0.0]) - h) + sigma * dW)
        x = np.concatenate([x[:2] + dt * x[2:], dq_next])
    return time.perf_counter() - start
