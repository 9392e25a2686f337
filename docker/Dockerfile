# Reference environment of fenics-hom: Debian 13 with FEniCSx 0.9 from Debian's packages.
# libopenblas0-pthread: Debian's torch and MUMPS otherwise run on the reference BLAS (torch
# reports BLAS_INFO=generic), which made a 256x32 matmul take 140 us and MUMPS factorizations 5x slower.
FROM debian:trixie
ENV DEBIAN_FRONTEND=noninteractive
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      python3-dolfinx-real python3-petsc4py python3-mpi4py python3-gmsh python3-meshio \
      python3-h5py python3-torch python3-pyvista python3-matplotlib python3-pytest \
      python3-scipy python3-shapely python3-pip python3-setuptools python3-wheel \
      libopenblas0-pthread openmpi-bin build-essential git ca-certificates \
 && rm -rf /var/lib/apt/lists/*
# tactile: pure-Python isohedral tilings (the structured cell's geometry); not packaged by Debian.
# docker/run mounts the host's CA bundle at /host-ca.crt during the build (TLS-inspecting proxies).
RUN if [ -f /host-ca.crt ]; then export PIP_CERT=/host-ca.crt; fi; \
    pip install --break-system-packages --no-deps tactile==0.1.0
# ipctk: the IPC Toolkit's Python bindings (barrier potential, its derivatives, continuous
# collision detection), the contact library the paper uses; cp313 wheels on PyPI.  1.6.0, not
# 1.6.1: the 1.6.1 x86_64 wheel is compiled with AVX-512 (objdump: ~17,000 zmm instructions,
# 1.6.0 none) and dies with SIGILL in CollisionMesh's constructor on CPUs without it (seen on
# an AVX2-only AMD EPYC); 1.6.0 gives the same scaled-cell energies to the printed digits.
RUN if [ -f /host-ca.crt ]; then export PIP_CERT=/host-ca.crt; fi; \
    pip install --break-system-packages --no-deps ipctk==1.6.0
# ruff: the lint run by .ci/run before the tests (rules in pyproject.toml).
RUN if [ -f /host-ca.crt ]; then export PIP_CERT=/host-ca.crt; fi; \
    pip install --break-system-packages --no-deps ruff==0.17.7
# mypy: the type check of the library run by .ci/run (settings in pyproject.toml); a layer of
# its own so that adding it did not rebuild the FEniCSx layer.
RUN apt-get update && apt-get install -y --no-install-recommends python3-mypy \
 && rm -rf /var/lib/apt/lists/*
# Editable install pointing at /src, where docker/run mounts the checkout: code edits need no rebuild.
COPY pyproject.toml README.md /src/
COPY fenics_hom /src/fenics_hom
COPY forms /src/forms
COPY meshes /src/meshes
RUN pip install --break-system-packages --no-deps --no-build-isolation -e /src
ENV OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_btl=self,vader \
    OMPI_MCA_rmaps_base_oversubscribe=1 PYTHONDONTWRITEBYTECODE=1 MPLBACKEND=Agg
WORKDIR /src
