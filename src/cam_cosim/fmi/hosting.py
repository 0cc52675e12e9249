"""What a host that is not Python needs to load cam-cosim's FMUs.

The built-in FMUs are pythonfmu FMUs: their shared library embeds the Python interpreter
but is not linked against ``libpython``, and it finds the standard library through
``PYTHONHOME``. A C/C++ host (libcosim, OMSimulator, Simulink, a hand-written loader)
therefore has to

* preload the interpreter's shared library (``LD_PRELOAD``); without it loading fails with
  ``undefined symbol: _Py_NoneStruct``;
* point ``PYTHONHOME`` at the same interpreter's prefix; with another one the FMU fails with
  ``No module named 'math'`` (or similar) when it is instantiated.

``PYTHONPATH`` is not needed: each FMU bundles pythonfmu's runtime and its model code.
:func:`host_environment` gives these lines for the interpreter it runs in; ``cam-cosim
host-env`` prints them.
"""

from __future__ import annotations

import os
import sys
import sysconfig

from ..errors import UsageError

__all__ = ["host_environment"]


def host_environment() -> dict[str, str]:
    """The environment a non-Python host sets to load our FMUs with this interpreter.

    Returns
    -------
    dict
        ``{"LD_PRELOAD": path of libpython, "PYTHONHOME": interpreter prefix}``.

    Raises
    ------
    UsageError
        If this interpreter has no shared ``libpython`` (a static build, as some
        distributions' and uv's Pythons are): a host cannot embed it.
    """
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    names = [sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")]
    lib = next((os.path.join(libdir, n) for n in names
                if n and ".so" in n and os.path.isfile(os.path.join(libdir, n))), None)
    if not sysconfig.get_config_var("Py_ENABLE_SHARED") or lib is None:
        raise UsageError.single(
            "host-env", f"{sys.executable} has no shared libpython (built without "
                        "--enable-shared), so a C host cannot embed it: use a Python built "
                        "with a shared library (pyenv: PYTHON_CONFIGURE_OPTS=--enable-shared)")
    return {"LD_PRELOAD": os.path.realpath(lib), "PYTHONHOME": sys.base_prefix}
