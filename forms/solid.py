r"""UFL forms of the periodic bending probe on a volumetric cell (tets or wedges, any degree).

Unknown: the displacement u of the rest cell X (mid-surface z = 0), and through the periodic
constraints a symmetric macro stretch.  First displace, then map: w = X + u is bent onto a
cylinder of curvature k along the direction d = (cos theta, sin theta, 0),

    x = Phi_k(w),  grad Phi_k = Q R_y(k w1') diag(1 + k w3, 1, 1) Q^T,

so the metric of the composite map is (grad Phi)^T grad Phi = G = I + g d d^T with
g = k w3 (2 + k w3): no 1/k, exact at k = 0, and the Green strain of x(X) is

    E = sym(grad u) + 1/2 grad u^T grad u + g/2 (F^T d)(F^T d)^T,   F = I + grad u.

Energy  Pi(u) = sum_materials int W_m(E) dx,  residual  dPi[v],  Jacobian  d^2 Pi[v, du].

Post-processing (one vector form, cell-wise, summed): energy, S_ab z, S_ab (S = dW/dE, the
second Piola-Kirchhoff stress in the material frame), sym(dW/dF)_ab (the average membrane force,
zero when the macro stretch is free), dW/dk (energy derivative along the curvature ray), and the
*conjugate moment*  M = sym(w3 (I + w3 kappa) tau),  tau = F S F^T,  the derivative of W with
respect to the curvature tensor kappa of the parallel-surface metric G = (I + w3 kappa)^2
(which is the metric above for kappa = k d d^T).  M : d d^T = dW/dk exactly, and M -> S z for
small strains; S z (the paper's moment) drifts from dpsi/dk once the macro F departs from I.
Curvature k, direction (cos, sin) and Lame parameters are fem.Constants: one JIT compile a cell.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import ufl

from . import jit
from .materials import energy, material_constants

QUANTITIES = ("energy", "m11", "m22", "m12", "n11", "n22", "n12", "p11", "p22", "p12", "dW_dk",
              "c11", "c22", "c12")


@dataclass
class CellForms:
    """A cell's compiled forms and the spaces and constants the probe drives them with; built
    by every cell model (solids here, shells in shell.py, rods in rods.py)."""
    V: Any
    u: Any
    k: Any           # fem.Constant: curvature magnitude (1/m)
    cs: Any          # fem.Constant: (cos theta, sin theta)
    lame: dict          # material index -> its fem.Constants ((lambda, mu), or (C, G, cs))
    energy: Any      # compiled forms
    residual: Any
    jacobian: Any
    quantities: Any
    Q: Any           # DG0 space of the quantities
    dx: Any
    E: Any = None    # the Green strain (ufl.variable)
    densities: tuple = ()  # (tag, W) per material
    stress_terms: tuple = ()   # (measure, 3x3 stress) for output, when not from densities
    u3_weights: Any = None  # compiled form int v3 dV: weights of the mean normal shift
    block: int = 3             # unknowns per node (displacement first)
    wrap: bool = False         # the mesh has a ghost layer beyond the far sides (shells)
    output_fields: tuple = ()  # (name, UFL cell quantity) for XDMF, else the stress S
    section: Any = None        # rods: the cross-section (config.CrossSection)


def build_cell(cell_mesh, config) -> CellForms:
    """The forms of a volumetric cell (the probe's entry point, as every cell model's)."""
    return build(cell_mesh, config.materials, config.mesh.degree, config.mesh.quadrature_degree)


def build(cell_mesh, materials, degree: int, quadrature_degree: int) -> CellForms:
    import basix.ufl
    import numpy as np
    from dolfinx import default_scalar_type, fem

    mesh = cell_mesh.mesh
    V = fem.functionspace(mesh, ("Lagrange", degree, (3,)))
    u = fem.Function(V, name="u")
    v, du = ufl.TestFunction(V), ufl.TrialFunction(V)
    X = ufl.SpatialCoordinate(mesh)
    k_c = fem.Constant(mesh, default_scalar_type(0.0))
    cs = fem.Constant(mesh, np.array([1.0, 0.0], dtype=default_scalar_type))
    dx = ufl.Measure("dx", domain=mesh, subdomain_data=cell_mesh.cell_tags,
                     metadata={"quadrature_degree": quadrature_degree})

    k = ufl.variable(k_c)
    # grad u itself is the variable: forming F = I + grad u first and subtracting I again
    # would cancel away the digits of tiny strains.
    H = ufl.variable(ufl.grad(u))
    d = ufl.as_vector([cs[0], cs[1], 0.0])
    w3 = X[2] + u[2]
    g = k * w3 * (2 + k * w3)
    Fd = d + H.T * d
    E = ufl.variable(ufl.sym(H) + 0.5 * H.T * H + 0.5 * g * ufl.outer(Fd, Fd))

    lame, Pi, q_terms, densities = {}, 0, 0, []
    Qel = basix.ufl.element("DG", mesh.basix_cell(), 0, shape=(len(QUANTITIES),))
    Qs = fem.functionspace(mesh, Qel)
    q = ufl.TestFunction(Qs)
    z = X[2]
    used = sorted({int(t) for t in cell_mesh.cell_tags.values})
    for tag in used:
        mat = materials[cell_mesh.material_names[tag - 1]]
        consts = material_constants(mesh, mat)
        lame[tag - 1] = consts
        W = energy(mat.model, E, consts)
        densities.append((tag, W))
        S = ufl.diff(W, E)
        P = ufl.diff(W, H)  # = dW/dF
        tau = (ufl.Identity(3) + H) * S * (ufl.Identity(3) + H).T
        Mc = ufl.sym(w3 * (tau + w3 * k * ufl.outer(d, d) * tau))
        vals = [W, S[0, 0] * z, S[1, 1] * z, S[0, 1] * z, S[0, 0], S[1, 1], S[0, 1],
                P[0, 0], P[1, 1], 0.5 * (P[0, 1] + P[1, 0]), ufl.diff(W, k),
                Mc[0, 0], Mc[1, 1], Mc[0, 1]]
        Pi = Pi + W * dx(tag)
        q_terms = q_terms + sum(val * q[i] for i, val in enumerate(vals)) * dx(tag)

    R = ufl.derivative(Pi, u, v)
    J = ufl.derivative(R, u, du)
    return CellForms(V, u, k_c, cs, lame, jit.form(Pi), jit.form(R), jit.form(J),
                      jit.form(q_terms), Qs, dx, E, tuple(densities),
                      u3_weights=jit.form(v[2] * dx))


def stress_form(forms: CellForms, q):
    """int S : q dx, for cell averages of the second Piola-Kirchhoff stress (output only;
    shells: the membrane stress resultant h C:eps)."""
    if forms.stress_terms:
        return sum(ufl.inner(S, q) * meas for meas, S in forms.stress_terms)
    return sum(ufl.inner(ufl.diff(W, forms.E), q) * forms.dx(tag) for tag, W in forms.densities)
