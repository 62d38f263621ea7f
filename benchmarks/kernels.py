"""Element-kernel time: the vmapped value + gradient + Hessian of the 21-DOF shell element.

    python benchmarks/kernels.py [--sizes 3000 11000] [--repeat 3]

Kernel: ``gelshell.shell.kinematics.element_energy`` (4 thickness points, "sin" variant) with
a St Venant-Kirchhoff plane-stress density (E = 1, nu = 0.3), value, ``jax.grad`` and
``jax.hessian`` vmapped over a batch and jitted; the same kernel that
tests/test_kinematics.py::test_large_vmapped_batch checks for LAPACK calls on 3000 elements.
Batch: random perturbations of one curved element (slots interior, free, mirror), t = 0.1.
Prints per batch size the compile + first call time, the least of --repeat calls and that
per element. The machines are shared and noisy: read ratios, not digits.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

E_MOD, NU = 1.0, 0.3


def kernel() -> Any:
    """Jitted, vmapped (energy, gradient (21,), Hessian (21, 21)) per element."""
    from gelshell._jax import jax_x64

    jax = jax_x64()
    from gelshell.shell import kinematics as K

    def svk(gbar: Any, g: Any) -> Any:
        c = K.mm2(K.inv2(gbar), g)
        e00, e11 = 0.5 * (c[0, 0] - 1.0), 0.5 * (c[1, 1] - 1.0)
        e01, e10 = 0.5 * c[0, 1], 0.5 * c[1, 0]
        tr = e00 + e11
        tr2 = e00 ** 2 + e11 ** 2 + 2.0 * e01 * e10
        return E_MOD / (2.0 * (1.0 - NU ** 2)) * ((1.0 - NU) * tr2 + NU * tr ** 2)

    def energy(x: Any, sign: Any, kind: Any, pp: Any, pn: Any, qbar: Any, t: Any) -> Any:
        q, phi = K.unflatten_dofs(x)
        return K.element_energy(q, phi, sign, kind, pp, pn, qbar, svk, t, 4, "sin")

    def vgh(*args: Any) -> tuple[Any, Any, Any]:
        return energy(*args), jax.grad(energy)(*args), jax.hessian(energy)(*args)

    return jax.jit(jax.vmap(vgh))


def random_batch(m: int, rng: np.random.Generator) -> list[Any]:
    """Kernel arguments for m random curved elements (reference qbar (m, 6, 3), DOFs (m, 21))."""
    import jax.numpy as jnp

    from gelshell.shell.stencil import FREE, INTERIOR, MIRROR

    xy = np.array([[0.0, 0.0], [1.0, 0.1], [0.2, 0.9], [1.1, 1.0], [-0.7, 0.6], [0.6, -0.8]])
    z = 0.3 * xy[:, 0] ** 2 + 0.2 * xy[:, 1] ** 2 - 0.15 * xy[:, 0] * xy[:, 1]
    q = np.column_stack([xy, z])  # on the curved surface of tests/test_kinematics.py
    kinds = (INTERIOR, FREE, MIRROR)
    pp, pn = np.zeros((3, 3)), np.zeros((3, 3))
    for i, k in enumerate(kinds):
        if k != INTERIOR:
            q[3 + i] = q[i]  # what build_stencils stores where there is no neighbour
        if k == MIRROR:
            a, b = q[(i + 1) % 3], q[(i + 2) % 3]
            n = np.cross(q[1] - q[0], q[2] - q[0])
            pn[i] = np.cross(b - a, n) / np.linalg.norm(np.cross(b - a, n))
            pp[i] = 0.5 * (a + b)
    el = dict(sign=np.array([1.0, -1.0, 1.0]), kind=np.array(kinds), pp=pp, pn=pn)
    qbar = q[None] + 0.05 * rng.normal(size=(m, 6, 3))
    qbar[:, 4], qbar[:, 5] = qbar[:, 1], qbar[:, 2]
    x = np.concatenate([(qbar + 0.02 * rng.normal(size=(m, 6, 3))).reshape(m, 18),
                        0.05 * rng.normal(size=(m, 3))], axis=1)
    tile = [np.repeat(el[k][None], m, 0) for k in ("sign", "kind", "pp", "pn")]
    return [jnp.asarray(a) for a in [x, *tile, qbar, np.full(m, 0.1)]]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="*", default=[3000, 11000])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    import jax

    kern = kernel()
    rng = np.random.default_rng(0)
    print(f"{'elements':>8s} {'compile s':>9s} {'vgh s':>7s} {'us/element':>10s}")
    for m in args.sizes:
        batch = random_batch(m, rng)
        t0 = time.perf_counter()
        jax.block_until_ready(kern(*batch))  # compile for this shape
        compile_t = time.perf_counter() - t0
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            jax.block_until_ready(kern(*batch))
            times.append(time.perf_counter() - t0)
        print(f"{m:8d} {compile_t:9.2f} {min(times):7.3f} {1e6 * min(times) / m:10.1f}",
              flush=True)


if __name__ == "__main__":
    main()
