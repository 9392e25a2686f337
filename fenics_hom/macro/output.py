"""Per-step output of a macro problem: its displacement (interpolated to P1; rods: without
their rotations) in one XDMF file, one time stamp per load step (ParaView reads it as a time
series, meshio's TimeSeriesReader too)."""
from __future__ import annotations


class StepWriter:
    def __init__(self, problem, path):
        from dolfinx import fem, io

        self.problem = problem
        self.block = getattr(problem, "block", 3)
        self.full = fem.Function(fem.functionspace(problem.mesh, ("Lagrange", 1, (self.block,))))
        V1 = fem.functionspace(problem.mesh, ("Lagrange", 1, (3,)))
        self.u1 = fem.Function(V1, name="u")
        self.path = str(path)
        self.file = io.XDMFFile(problem.mesh.comm, self.path, "w")
        self.file.write_mesh(problem.mesh)

    def write(self, t: float):
        self.full.interpolate(self.problem.u)
        self.u1.x.array[:] = self.full.x.array.reshape(-1, self.block)[:, :3].ravel()
        self.file.write_function(self.u1, float(t))

    def close(self):
        self.file.close()
        if self.problem.mesh.topology.cell_name() == "interval":
            # dolfinx names a mesh of intervals "PolyLine"; the XDMF standard's (and meshio's)
            # spelling is "Polyline" (ParaView reads either: its reader compares upper case)
            comm = self.problem.mesh.comm
            if comm.rank == 0:
                from ..io import atomic_write_text

                with open(self.path) as f:
                    text = f.read()
                atomic_write_text(self.path, text.replace('TopologyType="PolyLine"',
                                                          'TopologyType="Polyline"'))
            comm.Barrier()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
