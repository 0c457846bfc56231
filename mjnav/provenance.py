"""Where a result came from: package versions, the CPU and its numeric kernels, and
a digest of the code that builds the worlds.

Every bench JSON, training run and episode set records :func:`environment`; the
episode sets also record :func:`generator_digest`, so that a world that no longer
matches its set can be told apart as "the benchmark changed" (the digest differs)
or "this machine computes differently" (it does not). Nothing here imports the
simulator or torch: versions are read from the installed distributions.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import pathlib
import platform
import sys

from mjnav.resources import mjcf_path

SHAPING_PACKAGES = ("mujoco", "mujoco-core", "dm-control", "numpy", "scipy", "torch", "torchrl", "tensordict",
                    "trimesh")
"""Packages whose version can change an episode (physics, world generation, a learned
policy's arithmetic), recorded with every result."""
PUBLISHED_SIMULATOR = {"mujoco": "4.0.1", "dm-control": "1.0.52"}
"""The simulator the published results and episode records came from (the lock file's
versions). Other releases change contact results: the bench warns when it runs on one."""

_PACKAGE_ROOT = pathlib.Path(__file__).resolve().parent
_GENERATOR_SOURCES = ("sim/world.py", "sim/terrain.py", "sim/terrain_features.py", "sim/traversability.py",
                      "sim/planning.py", "sim/limits.py", "sim/portable_math.py", "sim/tiers.py",
                      "sim/spec_checks.py")


def package_version(name: str) -> "str | None":
    """The installed version of distribution ``name``, or None when it is not installed."""
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str:
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith(("model name", "hardware", "cpu model")):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def numpy_simd() -> dict:
    """numpy's SIMD levels: the compiled baseline and the dispatch targets this CPU runs."""
    try:
        from numpy._core import _multiarray_umath as umath
    except ImportError:  # numpy < 2
        from numpy.core import _multiarray_umath as umath
    found = [name for name in umath.__cpu_dispatch__ if umath.__cpu_features__.get(name)]
    return {"baseline": list(umath.__cpu_baseline__), "dispatch_found": found}


@functools.lru_cache(maxsize=1)
def environment() -> dict:
    """Versions, CPU, numeric kernels and the world generator's digest, as a JSON-safe dict."""
    return {
        "python": platform.python_version(),
        "packages": {name: package_version(name) for name in SHAPING_PACKAGES},
        "machine": platform.machine(),
        "cpu": _cpu_model(),
        "numpy_simd": numpy_simd(),
        # Kernel switches a user may have set; they change BLAS and numpy's dispatch.
        "kernel_settings": {k: os.environ[k] for k in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES",
                                                        "ATEN_CPU_CAPABILITY") if k in os.environ},
        "world_generator": generator_digest(),
    }


@functools.lru_cache(maxsize=1)
def generator_digest() -> str:
    """SHA-256 (first 16 hex digits) of the source of every module that shapes a world,
    and of the robot's MJCF (its mass and geometry set the terrain limits)."""
    h = hashlib.sha256()
    for rel in _GENERATOR_SOURCES:
        h.update(rel.encode())
        h.update((_PACKAGE_ROOT / rel).read_bytes())
    h.update(mjcf_path("diffdrive.xml").read_bytes())
    return h.hexdigest()[:16]


def spec_digest(spec) -> str:
    """SHA-256 (first 16 hex digits) of a tier spec's every number."""
    return hashlib.sha256(repr(spec).encode()).hexdigest()[:16]


def describe_machine(env: dict) -> str:
    """One phrase for a recorded :func:`environment`, e.g. ``x86_64 AMD EPYC, numpy 2.4.6 (X86_V3)``."""
    simd = env.get("numpy_simd", {})
    levels = "+".join(simd.get("dispatch_found") or simd.get("baseline") or ["?"])
    numpy_version = env.get("packages", {}).get("numpy", "?")
    settings = "".join(f", {k}={v}" for k, v in env.get("kernel_settings", {}).items())
    return f"{env.get('machine', '?')} {env.get('cpu', '?')}, numpy {numpy_version} ({levels}){settings}"


def simulator_warning() -> "str | None":
    """One line when this simulator is not the one the published results came from."""
    found = {name: package_version(name) for name in PUBLISHED_SIMULATOR}
    if found == PUBLISHED_SIMULATOR:
        return None
    have = ", ".join(f"{k} {v}" for k, v in found.items())
    want = ", ".join(f"{k} {v}" for k, v in PUBLISHED_SIMULATOR.items())
    return (f"warning: this simulator ({have}) is not the one mjnav's published results came from ({want}); "
            f"contact results differ between releases, so compare with them only statistically "
            f"(install from requirements.lock: bash scripts/install.sh)")


if __name__ == "__main__":  # pragma: no cover - a quick look at what gets recorded
    import json

    json.dump(environment(), sys.stdout, indent=1)
    print()
