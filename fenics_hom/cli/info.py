"""fenics-hom info [--json]: the environment, for bug reports (versions of the stack, PETSc's
MUMPS, torch's BLAS, MPI size)."""
from __future__ import annotations

import json
import platform


def add_args(p):
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")


def environment() -> dict:
    import importlib.metadata as md

    out: dict[str, object] = {"fenics-hom": _version(), "python": platform.python_version(),
           "machine": platform.machine(), "system": platform.platform()}
    for name in ("dolfinx", "ufl", "basix", "ffcx", "petsc4py", "mpi4py", "numpy", "scipy",
                 "h5py", "torch", "gmsh", "shapely", "tactile", "ipctk", "meshio"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            try:
                out[name] = getattr(__import__(name), "__version__", "installed")
            except ImportError:
                out[name] = None
    try:
        from petsc4py import PETSc

        out["petsc"] = ".".join(map(str, PETSc.Sys.getVersion()))
        out["petsc_mumps"] = PETSc.Sys.hasExternalPackage("mumps")
        out["petsc_scalar"] = str(PETSc.ScalarType.__name__)
    except ImportError:
        pass
    try:
        from mpi4py import MPI

        out["mpi"] = MPI.Get_library_version().splitlines()[0].strip()
        out["mpi_size"] = MPI.COMM_WORLD.size
    except ImportError:
        pass
    try:
        import torch

        cfg = torch.__config__.show()
        blas = [ln.split("BLAS_INFO=", 1)[1].split(",")[0] for ln in cfg.splitlines()
                if "BLAS_INFO=" in ln]
        out["torch_blas_build"] = blas[0] if blas else None
        out["torch_threads"] = torch.get_num_threads()
    except ImportError:
        pass
    import glob
    import os

    # the BLAS the dynamic linker resolves (Debian's alternatives: OpenBLAS or the reference)
    libs = glob.glob("/usr/lib/*/libblas.so.3")
    out["libblas"] = os.path.realpath(libs[0]) if libs else None
    return out


def _version() -> str:
    import importlib.metadata as md

    try:
        return md.version("fenics-hom")
    except md.PackageNotFoundError:
        return "unknown"


def run(args) -> int:
    env = environment()
    if args.json:
        print(json.dumps(env))
    else:
        width = max(map(len, env))
        for key, val in env.items():
            print(f"{key:<{width}}  {val}")
    return 0
