"""The benchmark runs on any machine (issue 20): worlds that do not depend on the
CPU's numeric kernels, a check that ignores last-bit noise and catches a 1 mm change,
errors that name the cause, the lock file, and provenance in every result."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import platform
import subprocess
import sys

import numpy as np
import pytest

from mjnav import provenance
from mjnav.errors import MjnavError
from mjnav.eval import episodes
from mjnav.sim import portable_math as pmath
from mjnav.sim.tiers import TIER_IDS, get_tier
from mjnav.sim.world import generate_world
from mjnav.sim.world_signature import SIGNATURE_TOLERANCE, compare_signatures, world_signature

ROOT = pathlib.Path(__file__).resolve().parent.parent


# ---- portable math ---------------------------------------------------------------

@pytest.mark.parametrize("name, lo, hi, max_ulp", [("exp", -60.0, 5.0, 2), ("sin", -40.0, 40.0, 2),
                                                   ("cos", -40.0, 40.0, 2), ("tan", -1.4, 1.4, 4),
                                                   ("arctan", -50.0, 50.0, 5), ("arctan", -1.0, 1.0, 5)])
def test_portable_functions_are_accurate_and_the_same_for_scalars_and_arrays(name, lo, hi, max_ulp):
    x = np.random.default_rng(7).uniform(lo, hi, 20000)
    ours, ref = getattr(pmath, name)(x), getattr(np, name)(x)
    ulps = np.abs(ours - ref) / np.spacing(np.abs(ref))
    assert ulps.max() <= max_ulp
    assert [getattr(pmath, name)(float(v)) for v in x[:300]] == ours[:300].tolist()


def test_portable_functions_edge_values():
    assert pmath.exp(0.0) == 1.0 and pmath.sin(0.0) == 0.0 and pmath.cos(0.0) == 1.0
    assert pmath.exp(-1000.0) == 0.0 and pmath.exp(1000.0) == math.inf
    out = pmath.exp(np.array([-1000.0, 0.0, np.nan]))
    assert out[0] == 0.0 and out[1] == 1.0 and np.isnan(out[2])
    assert pmath.arctan(math.inf) == pytest.approx(math.pi / 2) and pmath.arctan(-2.0) == -pmath.arctan(2.0)
    assert pmath.hypot(3.0, 4.0) == 5.0 and pmath.sum_of_squares([1.0, 2.0, 2.0]) == 9.0
    with pytest.raises(ValueError):
        pmath.sin(1e6)


def test_world_generation_calls_no_cpu_dependent_kernel(monkeypatch):
    # Every function whose last bit depends on the CPU (numpy's SIMD-dispatched
    # transcendentals, BLAS dot products, libm through the math module) is replaced by
    # one that raises; worlds of every published tier still generate.
    def forbidden(*_args, **_kwargs):
        raise AssertionError("a CPU-dependent kernel was called")

    for name in ("sin", "cos", "tan", "exp", "arctan", "arctan2", "hypot", "log", "dot", "inner", "matmul"):
        monkeypatch.setattr(np, name, forbidden)
    monkeypatch.setattr(np.linalg, "norm", forbidden)
    import mjnav.sim.world as world_module

    for module_name in ("world", "terrain", "planning", "limits", "traversability"):
        module = sys.modules[f"mjnav.sim.{module_name}"]
        if hasattr(module, "math"):
            fake = type(sys)("math")
            fake.__dict__.update({k: getattr(math, k) for k in ("sqrt", "ceil", "floor", "inf", "pi", "radians",
                                                                 "isfinite", "ldexp", "factorial")})
            monkeypatch.setattr(module, "math", fake)
    for tier in TIER_IDS:
        assert world_module.generate_world(get_tier(tier), 3).shortest_path_length > 0


# ---- the signature -----------------------------------------------------------------

@pytest.fixture(scope="module")
def published():
    """The first two episodes of the published high-v2 set and their worlds."""
    episode_set = episodes.load_episode_set("high-v2", 2, verify=False)
    spec = get_tier("high-v2")
    return episode_set, spec, [generate_world(spec, s) for s in episode_set.seeds]


def test_published_worlds_match_their_sets(published):
    episode_set, spec, worlds = published
    for i, world in enumerate(worlds):
        assert episodes.check_world(episode_set, spec, i, world) <= SIGNATURE_TOLERANCE


def _nudged(world, **changes):
    return dataclasses.replace(world, **changes)


def test_last_bit_noise_is_the_same_world(published):
    episode_set, spec, worlds = published
    w = worlds[0]
    noisy = _nudged(w, heights=np.nextafter(w.heights, np.inf), boxes=np.nextafter(w.boxes, -np.inf),
                    rocks=np.nextafter(w.rocks, np.inf), friction=np.nextafter(w.friction, np.inf))
    assert noisy.fingerprint() != w.fingerprint()
    deviation = episodes.check_world(episode_set, spec, 0, noisy)
    assert 0.0 < deviation < 1e-9


@pytest.mark.parametrize("part, change, message", [
    ("terrain", lambda w: _nudged(w, heights=_plus(w.heights, (57, 133), 1e-3)),
     r"terrain \(block x \+0\.\.\+5 m, y -5\.\.\+0 m\) off by 1\.\de-03"),
    ("obstacle", lambda w: _nudged(w, boxes=_plus(w.boxes, (3, 0), 1e-3)), r"obstacles \(static box 3 at .*\) off by"),
    ("mover", lambda w: _nudged(w, movers=w.movers[:2] + (dataclasses.replace(w.movers[2], speed=w.movers[2].speed
                                                                                 + 1e-3),) + w.movers[3:]),
     r"movers \(\w+ mover 2\) off by 1\.\de-03"),
    ("goal", lambda w: _nudged(w, goal=w.goal + [0.0, 1e-3]), r"goal \(y\) off by 1\.0e-03"),
    ("rock count", lambda w: _nudged(w, rocks=w.rocks[:-1]), r"rocks: 55 entries, the set has 56"),
])
def test_a_world_moved_by_1_mm_fails_naming_the_part(published, part, change, message):
    episode_set, spec, worlds = published
    with pytest.raises(MjnavError, match=message):
        episodes.check_world(episode_set, spec, 0, change(worlds[0]))


def _plus(array, index, delta):
    out = array.copy()
    out[index] += delta
    return out


def test_signature_has_every_part(published):
    _set, _spec, worlds = published
    parts = world_signature(worlds[0])
    assert list(parts) == ["terrain", "surface friction", "obstacles", "cylinders", "rocks", "movers", "start",
                           "goal", "shortest path"]
    assert len(parts["terrain"]) == 16 and len(parts["rocks"]) == len(worlds[0].rocks)
    assert compare_signatures(parts, worlds[0]) == (0.0, [])


# ---- the error tells a changed benchmark from a machine that computes differently --

def _moved(published):
    episode_set, spec, worlds = published
    return episode_set, spec, _nudged(worlds[0], boxes=_plus(worlds[0].boxes, (0, 1), 5e-3))


def test_mismatch_on_the_same_code_blames_the_machine(published):
    episode_set, spec, world = _moved(published)
    with pytest.raises(MjnavError, match="this machine computes differently from the one that wrote it .*numpy "
                                         ".*please report it"):
        episodes.check_world(episode_set, spec, 0, world)


def test_mismatch_after_a_code_change_says_the_benchmark_changed(published, monkeypatch):
    episode_set, spec, world = _moved(published)
    monkeypatch.setattr(provenance, "generator_digest", lambda: "0123456789abcdef")
    with pytest.raises(MjnavError, match="world-generation code differs .*the benchmark changed; bump the version"):
        episodes.check_world(episode_set, spec, 0, world)


def test_mismatch_after_a_spec_change_says_the_benchmark_changed(published):
    episode_set, _spec, world = _moved(published)
    with pytest.raises(MjnavError, match="tier's numbers differ .*the benchmark changed; bump the version"):
        episodes.check_world(episode_set, get_tier("high-v2", n_static=19), 0, world)


# ---- other kernel settings ---------------------------------------------------------

def kernel_settings() -> list[dict]:
    """Settings that make numpy and its BLAS compute as other CPUs do: other OpenBLAS
    cores (x86-64), and each numpy SIMD level above the baseline switched off."""
    out = []
    if platform.machine().lower() in ("x86_64", "amd64"):
        out += [{"OPENBLAS_CORETYPE": core} for core in ("Haswell", "Sandybridge", "Prescott")]
    found = provenance.numpy_simd()["dispatch_found"]
    out += [{"NPY_DISABLE_CPU_FEATURES": " ".join(found[k:])} for k in range(len(found))]
    return out


_FINGERPRINTS = """
import json, sys
from mjnav.eval import episodes
from mjnav.sim.tiers import TIER_IDS, get_tier
from mjnav.sim.world import generate_world
n = int(sys.argv[1])
out = {}
for tier in TIER_IDS:
    for split in episodes.SPLITS:
        s = episodes.load_episode_set(tier, n, verify=False, split=split)
        episodes.verify_episode_set(s)  # raises on a world beyond the tolerance
        out[s.id] = [generate_world(get_tier(tier), seed).fingerprint() for seed in s.seeds]
print(json.dumps(out))
"""


def _fingerprints_under(settings: dict, n: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")}
    env.update(settings)
    proc = subprocess.run([sys.executable, "-c", _FINGERPRINTS, str(n)], env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, f"{settings}: {proc.stderr[-2000:]}"
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_there_are_at_least_three_other_kernel_settings():
    assert len(kernel_settings()) >= 3 or platform.machine().lower() not in ("x86_64", "amd64")


@pytest.mark.parametrize("settings", kernel_settings(), ids=lambda s: ",".join(f"{k}={v}" for k, v in s.items()))
def test_other_kernels_regenerate_the_published_worlds_bit_for_bit(settings):
    # The first two worlds of every published set (both splits, every version): they
    # pass the set's check, and their bits are those of this machine's default kernels.
    assert _fingerprints_under(settings, 2) == _fingerprints_under({}, 2)


_CHECK_ALL = ["episodes", "--tier", "all", "--check"], ["episodes", "--tier", "all-v1", "--check"]


@pytest.mark.slow
@pytest.mark.parametrize("settings", kernel_settings(), ids=lambda s: ",".join(f"{k}={v}" for k, v in s.items()))
def test_every_published_set_checks_under_other_kernels(settings):
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")}
    env.update(settings)
    for argv in _CHECK_ALL:
        for split in episodes.SPLITS:
            proc = subprocess.run([sys.executable, "-m", "mjnav.cli", *argv, "--split", split], env=env,
                                  capture_output=True, text=True, timeout=900)
            assert proc.returncode == 0, f"{settings} {argv} {split}: {proc.stderr[-2000:]}"
            assert proc.stdout.count("regenerate their published worlds") == 3


# ---- pins, lock file, provenance ---------------------------------------------------

def _lock() -> dict:
    pins = {}
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"requirements.lock: {line!r} is not an exact pin"
            pins[name.lower().replace("_", "-")] = version
    return pins


def test_lock_file_pins_every_dependency_within_pyproject_ranges():
    from packaging.requirements import Requirement

    try:
        import tomllib
    except ImportError:  # Python 3.10
        tomllib = pytest.importorskip("tomli")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    pins = _lock()
    requirements = [Requirement(r) for r in project["dependencies"]]
    requirements += [Requirement(r) for extra in ("test", "ray") for r in project["optional-dependencies"][extra]
                     if not r.startswith(("setuptools", "wheel"))]
    for req in requirements:
        name = req.name.lower().replace("_", "-")
        assert name in pins, f"{name} is not in requirements.lock"
        assert req.specifier.contains(pins[name], prereleases=True), f"{name}=={pins[name]} is outside {req}"


def test_published_simulator_is_the_locked_one():
    pins = _lock()
    for name, version in provenance.PUBLISHED_SIMULATOR.items():
        assert pins[name] == version


def test_install_script_installs_from_the_lock_file():
    script = (ROOT / "scripts" / "install.sh").read_text()
    assert "-r requirements.lock" in script and "--no-deps -e" in script


def test_environment_names_versions_cpu_and_kernels():
    env = provenance.environment()
    assert set(env["packages"]) >= {"mujoco", "dm-control", "numpy", "torch"}
    assert env["packages"]["numpy"] == np.__version__
    assert env["machine"] and env["cpu"] and env["numpy_simd"]["baseline"]
    assert env["world_generator"] == provenance.generator_digest()
    json.dumps(env)


def test_simulator_warning_is_one_line(monkeypatch):
    monkeypatch.setattr(provenance, "package_version", lambda name: "9.9.9")
    line = provenance.simulator_warning()
    assert line.startswith("warning: this simulator (mujoco 9.9.9") and "\n" not in line
    monkeypatch.setattr(provenance, "package_version", lambda name: provenance.PUBLISHED_SIMULATOR[name])
    assert provenance.simulator_warning() is None


def test_bench_document_records_the_environment():
    from mjnav.eval import bench

    doc = bench.results_document([], {}, ["astar"])
    assert doc["environment"] == provenance.environment()
