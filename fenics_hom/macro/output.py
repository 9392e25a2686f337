"""Per-step output of a macro problem: its displacement (interpolated to P1; rods: without
their rotations) in one XDMF file, one time stamp per load step (ParaView reads it as a time
series, meshio's TimeSeriesReader too).  The files are written under a hidden partial name and
moved into place when the run closes them without an error, so a failed or killed case never
truncates the files of an earlier run."""
from __future__ import annotations

from pathlib import Path


class StepWriter:
    def __init__(self, problem, path):
        from dolfinx import fem, io

        self.problem = problem
        self.block = getattr(problem, "block", 3)
        self.full = fem.Function(fem.functionspace(problem.mesh, ("Lagrange", 1, (self.block,))))
        V1 = fem.functionspace(problem.mesh, ("Lagrange", 1, (3,)))
        self.u1 = fem.Function(V1, name="u")
        self.path = str(path)
        final = Path(path)
        # dolfinx names the HDF5 file after the XDMF file (.xdmf -> .h5) and refers to it by
        # that name inside the XDMF text
        self.partial = final.with_name(f".{final.stem}.partial.xdmf")
        self.file = io.XDMFFile(problem.mesh.comm, str(self.partial), "w")
        self.file.write_mesh(problem.mesh)

    def write(self, t: float):
        self.full.interpolate(self.problem.u)
        self.u1.x.array[:] = self.full.x.array.reshape(-1, self.block)[:, :3].ravel()
        self.file.write_function(self.u1, float(t))

    def close(self, keep: bool = True):
        """Close the files; keep: move them into place (else delete them: a failed case)."""
        import os

        from ..io import atomic_write_text

        self.file.close()
        comm = self.problem.mesh.comm
        comm.Barrier()
        if comm.rank == 0:
            final = Path(self.path)
            h5, final_h5 = self.partial.with_suffix(".h5"), final.with_suffix(".h5")
            if keep:
                text = self.partial.read_text().replace(h5.name, final_h5.name)
                # dolfinx names a mesh of intervals "PolyLine"; the XDMF standard's (and
                # meshio's) spelling is "Polyline" (ParaView reads either)
                text = text.replace('TopologyType="PolyLine"', 'TopologyType="Polyline"')
                os.replace(h5, final_h5)
                atomic_write_text(final, text)
            else:
                h5.unlink(missing_ok=True)
            self.partial.unlink(missing_ok=True)
        comm.Barrier()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        self.close(keep=exc_type is None)
