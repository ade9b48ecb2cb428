"""Run the mechanics and coupling tests under each OpenBLAS kernel this CPU can execute.

``make test-kernels`` (or ``python tests/kernels.py [pytest args]``). OpenBLAS picks its kernel at
load time from the CPU; ``OPENBLAS_CORETYPE`` overrides that choice for every OpenBLAS library in
the process (numpy's, scipy's and NGSolve's), and the kernels round differently. A probe process
loads the three libraries, factorises a matrix and prints the kernel each one runs (a library
without the requested kernel falls back to a relative: numpy's takes Katmai for Prescott and
Haswell for Zen). A kernel the CPU cannot execute (e.g. SkylakeX's AVX-512 on a CPU without it:
the probe dies of SIGILL), or one whose libraries run the same kernels as one already tested, is
skipped with a message. The exit status is that of the first failing kernel, 0 when every runnable
kernel passed.
"""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
KERNELS = ("Prescott", "Nehalem", "Sandybridge", "Haswell", "Zen", "SkylakeX", "Cooperlake")
TESTS = ("test_newton.py", "test_shell.py", "test_constitutive.py", "test_coupling.py",
         "test_tweezers.py", "test_electrodeform.py", "test_inverse.py", "test_coupled.py",
         "test_viscosity.py", "test_dynamics.py", "test_electrodeform_time.py", "test_laws.py",
         "test_coupled_auto.py", "test_arclength.py", "test_stability.py", "test_population.py",
         "test_shells.py", "test_nucleus.py", "test_network.py", "test_nucleus_electrodeform.py",
         "test_coupled_sensitivities.py")

PROBE = r"""
import ctypes, glob, os
import numpy, scipy, scipy.linalg, ngsolve
names = []
for pattern, symbol in (("numpy.libs/libscipy_openblas64_*.so", "scipy_openblas_get_corename64_"),
                        ("scipy.libs/libscipy_openblas-*.so", "scipy_openblas_get_corename"),
                        ("ngsolve_openblas/libopenblas*.so", "openblas_get_corename")):
    root = os.path.dirname(os.path.dirname(numpy.__file__))
    for path in glob.glob(os.path.join(root, pattern)):
        get = getattr(ctypes.CDLL(path), symbol)
        get.restype = ctypes.c_char_p
        names.append(get().decode())
a = numpy.random.default_rng(0).standard_normal((200, 200))
scipy.linalg.lu_factor(a @ a.T + 200 * numpy.eye(200))
print(" ".join(names))
"""


def kernels_run(kernel: str) -> tuple[str, ...] | None:
    """The kernels that numpy's, scipy's and NGSolve's OpenBLAS run when asked for `kernel`, or
    None if the CPU cannot execute it."""
    env = dict(os.environ, OPENBLAS_CORETYPE=kernel)
    probe = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True)
    if probe.returncode < 0:  # killed by a signal (SIGILL: an instruction the CPU lacks)
        return None
    if probe.returncode != 0 or len(probe.stdout.split()) != 3:
        raise RuntimeError(f"the OpenBLAS probe found not the three libraries (numpy's, scipy's, "
                           f"NGSolve's) under {kernel}: {probe.stdout!r} {probe.stderr[-500:]!r}")
    return tuple(probe.stdout.split())


def main(pytest_args: list[str]) -> int:
    status, tested = 0, {}
    for kernel in KERNELS:
        names = kernels_run(kernel)
        if names is None:
            print(f"== {kernel}: skipped, the CPU cannot execute it (the probe process died)",
                  flush=True)
            continue
        if names in tested:
            print(f"== {kernel}: skipped, the libraries run {', '.join(names)} as for "
                  f"{tested[names]}", flush=True)
            continue
        tested[names] = kernel
        print(f"== {kernel} (numpy, scipy, NGSolve run {', '.join(names)})", flush=True)
        env = dict(os.environ, OPENBLAS_CORETYPE=kernel)
        run = subprocess.run([sys.executable, "-m", "pytest", "-q", *pytest_args,
                              *(str(ROOT / "tests" / name) for name in TESTS)], env=env, cwd=ROOT)
        print(f"== {kernel}: {'passed' if run.returncode == 0 else 'FAILED'}", flush=True)
        status = status or run.returncode
    return status


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except RuntimeError as exc:  # the probe found no usable OpenBLAS: say so in one line
        sys.exit(f"tests/kernels.py: {exc}")
