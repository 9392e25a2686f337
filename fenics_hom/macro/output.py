"""Per-step output of a macro problem: its displacement (interpolated to P1) in one XDMF file,
one time stamp per load step (ParaView reads it as a time series)."""
from __future__ import annotations


class StepWriter:
    def __init__(self, problem, path):
        from dolfinx import fem, io

        self.problem = problem
        V1 = fem.functionspace(problem.mesh, ("Lagrange", 1, (3,)))
        self.u1 = fem.Function(V1, name="u")
        self.file = io.XDMFFile(problem.mesh.comm, str(path), "w")
        self.file.write_mesh(problem.mesh)

    def write(self, t: float):
        self.u1.interpolate(self.problem.u)
        self.file.write_function(self.u1, float(t))

    def close(self):
        self.file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
