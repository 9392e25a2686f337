"""Run a Python snippet on one or more MPI ranks and read the JSON line it prints as
"RESULT {...}" (tests comparing serial and distributed runs of the same problem)."""
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[1]


def run_result(code: str, ranks: int, *args: str, timeout: float = 600) -> dict:
    cmd = [sys.executable, "-c", code, *args]
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), "--oversubscribe"] + cmd
    env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1"}
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout, cwd=ROOT)
    line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")]
    assert line, p.stdout + p.stderr
    return json.loads(line[0][len("RESULT "):])
