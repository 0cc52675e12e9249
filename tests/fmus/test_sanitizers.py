"""The native twins and the compiled lane under AddressSanitizer and UndefinedBehaviorSanitizer.

The twins and the lane are built with ``-fsanitize=address,undefined`` (``CAM_COSIM_SANITIZE``,
:func:`cam_cosim.fmi.native_build.cflags`; cache entries of their own), and a child Python with the
sanitizer runtime preloaded (and ``PYTHONMALLOC=malloc``, so that every allocation of the
process, Python's and pythonfmu's included, goes through ASan's checked allocator) runs

* the twin kit on every twin: random cases against the pythonfmu twin (bit for bit),
  extreme parameters and steps, and damaged serialized states;
* one short Case B on the native FMUs (two of its variants: FNTSMC-LESO with the
  disturbance, LADRC), through the compiled lane.

Any sanitizer report stops the child (no recovery) and fails the test. This is the CI job
the sanitizers need: the README test command runs it with the rest.
"""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from cam_cosim.fmi import native_build

HERE = Path(__file__).resolve().parents[1]   # tests/
REPO = HERE.parent

#: Per twin in the child: random cases, extreme cases, damaged states.
CASES = (2, 2, 8)


def _runtime(name: str) -> str | None:
    """The path of a sanitizer runtime library of the C compiler, if it has one."""
    try:
        cc = native_build.find_compiler()
        done = subprocess.run(cc + [f"-print-file-name={name}"], capture_output=True,
                              text=True, timeout=30)
    except (native_build.NoCompilerError, OSError, subprocess.SubprocessError):
        return None
    path = done.stdout.strip()
    return path if os.path.isabs(path) and os.path.exists(path) else None


def _environment(cache: Path) -> dict:
    asan = _runtime("libasan.so")
    if asan is None:
        pytest.skip("the C compiler has no AddressSanitizer runtime (libasan)")
    # libstdc++ loaded first: pythonfmu's runtime and matplotlib throw C++ exceptions, which
    # ASan intercepts only if it finds libstdc++ when it starts.
    preload = [asan] + [p for p in [_runtime("libstdc++.so")] if p]
    env = dict(os.environ, CAM_COSIM_SANITIZE="address,undefined",
               CAM_COSIM_CACHE=str(cache), LD_PRELOAD=" ".join(preload),
               PYTHONMALLOC="malloc", MPLBACKEND="Agg",
               # Python's own allocations live until exit: leaks are not this test's business
               ASAN_OPTIONS="detect_leaks=0:abort_on_error=1:halt_on_error=1",
               UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1")
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), env.get("PYTHONPATH", "")]).strip(os.pathsep)
    return env


_CHILD = f"""
import sys
import zipfile

import native_twin_kit as kit
from cam_cosim.cli import main
from cam_cosim.fmi.fmu_build import BUILTIN_FMUS
from cam_cosim.engine.lane import lane_library, library_file
from cam_cosim.fmi.native_build import ensure_native, find_compiler

def sanitized(data):
    return b"__asan_init" in data

found = []
for name in sorted(BUILTIN_FMUS):
    with zipfile.ZipFile(ensure_native(name)) as z:
        lib = [m for m in z.namelist() if m.startswith("binaries/")][0]
        assert sanitized(z.read(lib)), name + " is not sanitized"
    for seed in range({CASES[0]}):
        case = kit.random_case(name, seed)
        diff = kit.compare(name, case, state_check=case.steps // 2)
        if diff:
            found.append(case.description + ": " + diff)
    for seed in range({CASES[1]}):
        case = kit.extreme_case(name, seed)
        diff = kit.compare(name, case)
        if diff:
            found.append(case.description + ": " + diff)
    found += kit.fuzz_native_states(name, 0, rounds={CASES[2]})
assert lane_library() is not None, "the lane did not build"
assert sanitized(library_file(find_compiler()).read_bytes()), "the lane is not sanitized"
print("\\n".join(found) or "kit: clean", flush=True)
# one short Case B on the native FMUs through the lane: FNTSMC-LESO with the disturbance
# source, and LADRC (PID's twin runs in the kit above)
code = main(["run", sys.argv[1], "--fmus", "native", "--stop", "1.1", "--variant",
             "table2_disturbed", "--variant", "ladrc", "--no-plots", "--no-progress",
             "--out", sys.argv[2]])
sys.exit(1 if found else code)
"""


@pytest.mark.integration
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="LD_PRELOAD of the runtime")
@pytest.mark.skipif(not native_build.native_available(), reason="no C compiler")
def test_the_twins_and_the_lane_run_clean_under_asan_and_ubsan(tmp_path, fmu_cache):
    # The session's cache: its pythonfmu FMUs serve as they are; the sanitized twins and
    # lane have keys of their own (the flags are part of them), built here, where the
    # compiler does not run under the preloaded runtime.
    env = _environment(fmu_cache)
    from cam_cosim.fmi.fmu_build import BUILTIN_FMUS, ensure_built
    from cam_cosim.engine.lane import library_file

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CAM_COSIM_SANITIZE", "address,undefined")
        with ThreadPoolExecutor(2) as pool:   # two compilers at once
            list(pool.map(lambda name: native_build.ensure_native(name, fmu_cache),
                          sorted(BUILTIN_FMUS)))
        for name in BUILTIN_FMUS:
            ensure_built(name, fmu_cache)
        mp.setenv("CAM_COSIM_CACHE", str(fmu_cache))
        library_file(native_build.find_compiler())
    out = tmp_path / "case_b"
    child = subprocess.run([sys.executable, "-c", _CHILD,
                            str(REPO / "scenarios" / "case_b.toml"), str(out)],
                           env=env, capture_output=True, text=True, timeout=900, cwd=HERE)
    report = child.stdout[-3000:] + child.stderr[-6000:]
    assert child.returncode == 0 and "kit: clean" in child.stdout, report
    assert "Sanitizer" not in child.stderr and "runtime error" not in child.stderr, report
    assert "lane is off" not in child.stderr and (out / "metrics.json").is_file(), report
