"""Compiling a mechanism's scalar functions into the engine's kernel, once per mechanism.

numba's disk cache keys a compiled function to the file that defines it, and treats the
globals it calls as constants of the compilation. The kernel (kernel.py) calls the
mechanism's functions through the globals ``user_*``; so each mechanism gets its own copy of
kernel.py, named after a digest of what the compilation depends on (the template,
linalg.py and this file, whose options compile the functions; the source files of the mechanism's functions, which optional functions it gives), loaded with those
globals bound. A second process (a new run, a spawned worker) finds the same file and numba
loads the kernel from its cache instead of compiling it; a changed plug-in file has another
digest (as does the same file at another path, another module, whose name numba's cached
code records), so a stale kernel is never loaded. The file is written once, atomically, so that
workers starting together never read half of it.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
import threading
from pathlib import Path
from types import ModuleType

from numba import njit
from numba.core.registry import CPUDispatcher

from .linalg import JIT as JIT_OPTIONS

TEMPLATE = Path(__file__).with_name("kernel.py")
SHARED = tuple(Path(__file__).with_name(n) for n in ("linalg.py", "borrow.py"))  # compiled into every kernel: its digest
REQUIRED = ("initial_guess", "residual", "quantities", "values")
OPTIONAL = ("jac_v", "jac_u", "residual_scale", "checks", "constraints", "kinematic_jacobian", "prepare",
            "jacobians", "conditioning_measure", "assembly_margin", "step", "begin", "begin_margin")
_BUILT: dict[str, ModuleType] = {}
_LOCK = threading.Lock()


def jit(fn=None, **options):
    """numba.njit with the engine's options (cached, no GIL, numpy's error model: a division by
    zero gives inf or NaN instead of raising). For the helpers a mechanism's functions call."""
    opts = {**JIT_OPTIONS, **options}
    if opts.get("fastmath"):
        raise ValueError("fastmath is refused: it lets the compiler assume no NaN or inf, and the engine "
                         "reads NaN as 'this test fails'")
    return njit(**opts) if fn is None else njit(**opts)(fn)


def compiled(fn):
    """fn as a numba dispatcher: as given if it is one, else compiled with the engine's options but
    not cached on its own: it is compiled into the kernel, which is cached (and numba's cache of a
    function, found by its file's content, would follow a copy of the file to where it no longer
    imports)."""
    if isinstance(fn, CPUDispatcher):
        if fn.targetoptions.get("fastmath"):
            raise ValueError(f"{fn.__name__} is compiled with fastmath, which the engine refuses")
        return fn
    return jit(fn, cache=False, inline="always")


def cache_dir() -> Path | None:
    """Where the kernels' files go: $PENALOPT_ENGINE_CACHE, else beside numba's cache
    ($NUMBA_CACHE_DIR), else the user's cache folder; None where none is writable."""
    env = os.environ.get("PENALOPT_ENGINE_CACHE")
    if env:
        base = Path(env)
    elif os.environ.get("NUMBA_CACHE_DIR"):
        base = Path(os.environ["NUMBA_CACHE_DIR"]) / "penalopt-engine"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "penalopt" / "engine"
    try:
        base.mkdir(parents=True, exist_ok=True)
        probe = base / f".write-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError:
        return None
    return base


def _source_digest(fn) -> str | None:
    """A digest of the file that defines fn (so that its helpers count too), or of its own source,
    with the module's name (numba's cached code imports the modules of the functions it compiled
    in, so a copy of a plug-in file, which is another module, needs its own kernel); None where
    Python has no source (a function made by exec)."""
    py = getattr(fn, "py_func", fn)
    where = f"{py.__module__}:{py.__qualname__}"
    try:
        path = inspect.getsourcefile(py)
        if path and Path(path).is_file():
            return hashlib.sha256(Path(path).read_bytes()).hexdigest() + "@" + where
        return hashlib.sha256(inspect.getsource(py).encode()).hexdigest() + "@" + where
    except (OSError, TypeError):
        return None


def compile_mechanism(functions: dict[str, object]) -> ModuleType:
    """The kernel module of a mechanism from its functions ({name: function or None}; REQUIRED
    must be there, OPTIONAL may be None): run_parallel and run_serial bound to them."""
    missing = [name for name in REQUIRED if functions.get(name) is None]
    if missing:
        raise TypeError(f"an engine mechanism must define {', '.join(missing)}")
    fns = {name: (compiled(functions[name]) if functions.get(name) is not None else None) for name in REQUIRED + OPTIONAL}
    parts = [hashlib.sha256(b"".join(f.read_bytes() for f in (TEMPLATE, *SHARED, Path(__file__)))).hexdigest()]
    cacheable = True
    for name in REQUIRED + OPTIONAL:
        if fns[name] is None:
            parts.append(f"{name}=-")
            continue
        digest = _source_digest(fns[name])
        cacheable &= digest is not None
        parts.append(f"{name}={digest}")
    key = hashlib.sha256("\n".join(parts).encode()).hexdigest()[:20]
    if not cacheable:  # no source to key the cache to: compiled in this process only
        key += f"_{os.getpid()}_{id(fns['residual'])}"
    with _LOCK:
        if key in _BUILT:
            return _BUILT[key]
        base = cache_dir() if cacheable else None
        if base is None:
            base = Path(tempfile.mkdtemp(prefix="penalopt-engine-"))
        path = base / f"engine_{key}.py"
        if not path.is_file():
            tmp = base / f".engine_{key}.{os.getpid()}.tmp"
            tmp.write_bytes(TEMPLATE.read_bytes())
            os.replace(tmp, path)  # atomic: a worker never reads half a file
        name = f"penalopt_engine_{key}"
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        for fname, fn in fns.items():
            setattr(module, f"user_{fname}", fn)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        _BUILT[key] = module
        return module
