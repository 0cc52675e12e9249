"""Build the native (C) twins of the built-in FMUs, and cache them by source content.

Each built-in FMU ``NAME`` has a C twin: ``fmus/native/NAME.c`` (the adapter, mirroring
``fmus/NAME.py``), linked with the shared FMI layer ``fmus/native/common/`` and the C twins
of the pure model functions, each beside its Python module in ``fmus/models/`` (``pid.c``
and ``pid.h`` beside ``pid.py``). The variables are generated from the pythonfmu adapter's
declarations (:mod:`cam_cosim.fmi.native_interface`). The result is a plain FMI 2.0
co-simulation FMU: a shared library and its model description, with no Python at run time.

Compiler: ``$CC`` if set, else ``cc``, else ``gcc``; flags ``-std=c99 -O2 -ffp-contract=off``
(no contraction into fused multiply-adds, no fast-math), so that every operation rounds as
CPython's does and the twin follows its Python model bit for bit.

The cache is ``$CAM_COSIM_CACHE/native/<key>/`` (see :func:`cam_cosim.fmi.fmu_build.cache_dir`),
the key hashing every C source, every Python source the interface is generated from, the
compiler's identity and the flags; each entry is stored with its digest and verified before
use (:mod:`cam_cosim.fmi.build_cache`).
"""

from __future__ import annotations

import hashlib
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import fmpy

from . import native_interface
from ..errors import BuildError, CompilerError, UsageError
from ..safe_io import write_file
from .build_cache import cached, store
from .fmu_catalog import BUILTIN_FMUS, cache_dir, fmu_sources_dir

__all__ = ["NoCompilerError", "CFLAGS", "SANITIZE_ENV", "cflags", "find_compiler",
           "native_sources_dir", "models_dir", "native_available", "shared_library_suffix",
           "compile_shared_library", "build_native", "ensure_native", "cached_native"]

#: Compiler flags of every native FMU: C99, optimised, no fused multiply-add contraction.
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared",
          "-Wall", "-Wextra", "-Wno-unused-parameter", "-Wno-unused-function")

#: Environment variable naming sanitizers to build the twins and the lane with
#: (``address,undefined``), for the sanitizer test: added as ``-fsanitize=...`` with frame
#: pointers, debug information and no recovery (the first error stops the process). The
#: flags are part of the cache key, so these builds never mix with the plain ones. A process
#: loading them must have the sanitizer runtime preloaded (``LD_PRELOAD``).
SANITIZE_ENV = "CAM_COSIM_SANITIZE"

_PACKAGE_DIR = Path(__file__).resolve().parent


class NoCompilerError(UsageError):
    """No C compiler was found for building the native FMUs (the command line exits 2)."""


def cflags() -> tuple[str, ...]:
    """:data:`CFLAGS`, plus the sanitizer flags :data:`SANITIZE_ENV` asks for.

    Raises
    ------
    UsageError
        If :data:`SANITIZE_ENV` is not a comma-separated list of names.
    """
    wanted = os.environ.get(SANITIZE_ENV, "").strip()
    if not wanted:
        return CFLAGS
    if not re.fullmatch(r"[a-z]+(,[a-z]+)*", wanted):
        raise UsageError.single(SANITIZE_ENV, f"expected sanitizer names such as "
                                              f"'address,undefined', got {wanted!r}",
                                file="environment")
    # -O1 (the last -O wins) and line tables only (-g1): what the sanitizers are usually
    # run with, and faster to compile with their instrumentation (the nine twins: 23 s of
    # CPU against 36 s with -O2 -g, measured); the results are the same: -ffp-contract=off
    # and no fast-math keep every rounding, and the kit compares them bit for bit.
    return CFLAGS + (f"-fsanitize={wanted}", "-fno-sanitize-recover=all",
                     "-fno-omit-frame-pointer", "-g1", "-O1")


def native_sources_dir() -> Path:
    """Folder of the C adapters and the shared FMI layer (``fmus/native``); the model
    functions' C twins are beside their Python modules, in :func:`models_dir`."""
    return fmu_sources_dir() / "native"


def models_dir() -> Path:
    """Folder of the model modules and their C twins (``fmus/models``: ``pid.py`` beside
    ``pid.c`` and ``pid.h``)."""
    return fmu_sources_dir() / "models"


def find_compiler() -> list[str]:
    """The C compiler command: ``$CC`` (split like a shell word list), else cc, else gcc.

    Raises
    ------
    NoCompilerError
        If none is found.
    """
    env = os.environ.get("CC", "").strip()
    if env:
        try:
            words = shlex.split(env)
        except ValueError as exc:   # an unclosed quotation
            raise CompilerError.single("CC", f"$CC is {env!r}, which cannot be read as a "
                                             f"command ({exc}); set CC to a C compiler",
                                       file="environment") from None
        if words and shutil.which(words[0]):
            return words
        raise NoCompilerError.single(
            "CC", f"$CC is {env!r}, which is not an executable; install a C compiler "
            "(e.g. 'apt-get install gcc') or set CC to one", file="environment")
    for name in ("cc", "gcc"):
        path = shutil.which(name)
        if path:
            return [path]
    raise NoCompilerError.single(
        "CC", "no C compiler found for the native FMUs (looked for $CC, cc and gcc); "
        "install one (e.g. 'apt-get install gcc') or set CC", file="environment")


def native_available() -> bool:
    """Whether a C compiler is there to build the native FMUs."""
    try:
        find_compiler()
    except NoCompilerError:
        return False
    return True


def _compiler_identity(cc: list[str]) -> str:
    try:
        out = subprocess.run(cc + ["--version"], capture_output=True, text=True, timeout=30)
        return f"{shlex.join(cc)}\n{out.stdout.splitlines()[0] if out.stdout else ''}"
    except (OSError, subprocess.SubprocessError):
        return shlex.join(cc)


def _c_sources(name: str) -> list[Path]:
    root = native_sources_dir()
    adapter = root / f"{name}.c"
    if not adapter.is_file():
        raise BuildError(f"no native source {adapter} for the built-in FMU {name!r}")
    shared = sorted((root / "common").glob("*.c")) + sorted(models_dir().glob("*.c"))
    return [adapter] + shared


def _headers() -> list[Path]:
    root = native_sources_dir()
    return sorted((root / "common").glob("*.h")) + sorted(models_dir().glob("*.h"))


def _python_sources(name: str) -> list[Path]:
    root = fmu_sources_dir()
    script = root / BUILTIN_FMUS[name].script
    return ([script, root / "fmu_base.py", _PACKAGE_DIR / "native_interface.py"]
            + sorted(models_dir().glob("*.py")))


def _content_key(name: str, cc: list[str]) -> str:
    h = hashlib.sha256()
    h.update(f"native {name}\n{_compiler_identity(cc)}\n{' '.join(cflags())}\n".encode())
    h.update(f"{fmpy.platform}\n".encode())
    root = fmu_sources_dir()
    for path in _c_sources(name) + _headers() + _python_sources(name):
        try:
            rel = str(path.relative_to(root))
        except ValueError:
            rel = path.name
        h.update(rel.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:12]


def shared_library_suffix() -> str:
    """The file ending of a shared library on this platform."""
    return {"win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")


def compile_shared_library(cc: list[str], sources, include_dirs, target: Path,
                           what: str) -> Path:
    """Compile C sources into the shared library ``target`` with :func:`cflags`.

    Raises
    ------
    CompilerError
        Naming ``what`` and the compiler: when it cannot be run, exits with an error (its
        message quoted; that it printed none said so), or exits 0 and writes no library.
    """
    command = (cc + list(cflags()) + [f"-I{d}" for d in include_dirs]
               + [str(p) for p in sources] + ["-lm", "-o", str(target)])
    who = shlex.join(cc)
    env = None
    if os.environ.get(SANITIZE_ENV, "").strip():
        # A process testing sanitized builds preloads the sanitizer runtime; the compiler
        # must not run under it (many times slower).
        env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONMALLOC")}
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=300,
                              errors="replace", env=env)
    except (OSError, subprocess.SubprocessError) as exc:
        raise _compiler_error(f"compiling {what} with {who} failed: {exc}") from None
    if done.returncode != 0:
        said = (done.stderr or done.stdout).strip()[-4000:]
        raise _compiler_error(f"compiling {what} with {who} failed (exit status "
                              f"{done.returncode})"
                              + (f":\n{said}" if said else "; it printed nothing"))
    try:
        size = target.stat().st_size if target.is_file() else 0
    except OSError:
        size = 0
    if size == 0:
        raise _compiler_error(f"compiling {what} with {who} wrote no library: it exited 0 "
                              f"but {target.name} is {'empty' if target.exists() else 'missing'}"
                              "; is $CC a C compiler?")
    return target


def _compiler_error(message: str) -> CompilerError:
    return CompilerError.single("CC", message, file="environment")


def build_native(name: str, out_dir: str | os.PathLike) -> Path:
    """Build the native twin of the built-in FMU ``name`` into ``out_dir``.

    Parameters
    ----------
    name : str
        A key of :data:`cam_cosim.fmi.fmu_build.BUILTIN_FMUS`.
    out_dir : path-like
        Destination folder; the FMU is ``<ClassName>Native.fmu``.

    Returns
    -------
    Path
        The written ``.fmu``.

    Raises
    ------
    NoCompilerError
        No C compiler.
    BuildError
        The sources do not compile (the compiler's message is in the error), or the
        interface cannot be generated.
    """
    if name not in BUILTIN_FMUS:
        raise BuildError(f"{name!r} is not a built-in FMU")
    cc = find_compiler()
    key = _content_key(name, cc)
    module = "cam_cosim_fmus." + Path(BUILTIN_FMUS[name].script).stem
    interface = native_interface.interface_of(native_interface.adapter_class(module))
    guid = native_interface.guid_for(key)
    identifier = interface.model_identifier
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    root = native_sources_dir()
    with tempfile.TemporaryDirectory(prefix="cam_cosim_native_") as tmp:
        stage = Path(tmp)
        generated = stage / "generated"
        generated.mkdir()
        (generated / "cam_variables.h").write_text(
            native_interface.generate_header(interface, guid))
        (generated / "cam_constants.h").write_text(
            native_interface.generate_constants_header())
        library = stage / f"{identifier}{shared_library_suffix()}"
        fmi_headers = Path(fmpy.__file__).parent / "c-code"
        compile_shared_library(cc, _c_sources(name),
                               [generated, root / "common", models_dir(), fmi_headers],
                               library, f"the native {name} FMU")
        archive = stage / f"{identifier}.fmu"
        with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml",
                       native_interface.generate_model_description(interface, guid))
            z.write(library, f"binaries/{fmpy.platform}/{library.name}")
            # The sources, so that a tool on another platform can rebuild the library.
            for path in _c_sources(name) + _headers():
                z.write(path, f"sources/{path.relative_to(fmu_sources_dir()).as_posix()}")
            for header in ("cam_variables.h", "cam_constants.h"):
                z.write(generated / header, f"sources/generated/{header}")
        target = out_dir / archive.name
        write_file(target, archive.read_bytes())   # readers never see a half-written FMU
    return target


def ensure_native(name: str, cache: Path | None = None) -> Path:
    """The cached native twin of the built-in FMU ``name``, built if missing or stale.

    Parameters
    ----------
    name : str
        A key of :data:`cam_cosim.fmi.fmu_build.BUILTIN_FMUS`.
    cache : Path, optional
        Cache root; default :func:`cam_cosim.fmi.fmu_build.cache_dir`.
    """
    folder = _cache_folder(name, cache)
    existing = cached(folder, "*.fmu", "FMU")
    if existing is not None:
        return existing
    with tempfile.TemporaryDirectory(prefix="cam_cosim_native_") as tmp:
        return store(folder, build_native(name, tmp))


def _cache_folder(name: str, cache: Path | None) -> Path:
    if name not in BUILTIN_FMUS:
        raise BuildError(f"{name!r} is not a built-in FMU")
    return (cache or cache_dir()) / "native" / _content_key(name, find_compiler())


def cached_native(name: str, cache: Path | None = None) -> Path | None:
    """The native twin :func:`ensure_native` would return, if it is built already (and
    verified, :func:`cam_cosim.fmi.build_cache.cached`; None: it must be built first; nothing is
    built here).

    Raises
    ------
    NoCompilerError
        If there is no C compiler (the cache is keyed by the compiler).
    """
    return cached(_cache_folder(name, cache), "*.fmu", "FMU")

