"""Every form of the project is compiled here, with one set of C compiler flags.

FFCx's kernels are long sums of products at each quadrature point.  Letting the compiler
reassociate them (and use reciprocals, ignore errno and the sign of zero) vectorizes those
sums: the homogenized sheet's and the native solids' Jacobians assemble faster, and at -O3
the sheet's interior-facet kernel also compiles faster than at FFCx's default -O2
(benchmarks/results/jit_flags.md, written by `docker/run python3 benchmarks/jit_flags.py`).
Only round-off changes; nothing assumes finite values (-ffinite-math-only is not among them,
so a NaN still propagates to the Newton checks that refuse it), and there is no
-march=native, so a JIT cache shared between machines stays valid on another CPU."""
from __future__ import annotations

COMPILE_ARGS = ["-O3", "-g0", "-fno-math-errno", "-fno-trapping-math", "-fno-signed-zeros",
                "-fassociative-math", "-freciprocal-math"]


def form(f):
    """dolfinx.fem.form(f) compiled with COMPILE_ARGS; the user's other JIT options (cache,
    timeout: dolfinx_jit_options.json) still apply."""
    from dolfinx import fem

    return fem.form(f, jit_options={"cffi_extra_compile_args": list(COMPILE_ARGS)})
