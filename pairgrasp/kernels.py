"""The compiled kernels: the inner loops of the depth image's back-projection, the rays' look-up,
the mirror completion's look-ups, the pair search, the scoring and the collision check, compiled
ahead of time.

The loops are numba functions, declared in their stages (perception/camera.py,
perception/visibility.py, perception/completion.py, method/pairs.py, method/scoring.py,
reach/collision.py) with ``@kernel(returns, *args)`` and numba's type names. Loading numba and
its cached kernels costs about 0.6 s of every one-shot command (importing numba, setting up its
compiler, reading the cache), so the kernels are compiled once, ahead of time, with numba's
``numba.pycc`` into one extension module that imports in milliseconds without numba:

- ``python -m pairgrasp.kernels`` builds it (scripts/setup.sh runs it after the install); the
  first call of a kernel builds it when it is missing, saying so on stderr ("pairgrasp:
  compiling kernels (first run only, about 30 s)"). The build runs in a separate process and
  under a file lock, so that processes starting together build it once.
- It lives in ``pairgrasp/_compiled/``, or when the package's folder is read-only in
  ``~/.cache/pairgrasp/`` (``$XDG_CACHE_HOME``); ``PAIRGRASP_KERNEL_DIR`` overrides both. Its name
  carries a hash of the kernels' code, their signatures and options, the module constants they
  read, numpy's version, Python's and the CPU's: a changed kernel gets a new module.
- It is built for this machine's CPU (numba's 'host', as its JIT does) and each kernel keeps its
  own options (fastmath ...), so it computes what the JIT computes (tests/test_kernels.py compares
  the grasps of both). ``nogil`` is not kept: no caller runs kernels on threads.
- Where it cannot be built (no C compiler or Python headers), numba's JIT runs the same code,
  with its on-disk cache, after a one-line warning; ``PAIRGRASP_KERNELS=jit`` asks for the JIT.

The compiled module checks no types, so each call checks its arrays against the declared
signature (dtype, dimensions, C order, writeable unless declared ``readonly``) and raises
TypeError naming the kernel and the argument: a wrong array never reaches compiled code.
"""
from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import platform
import re
import sys
import threading
from pathlib import Path

import numpy as np

FORMAT = 1                      # bump when the library's layout or this module's build changes
KERNEL_MODULES = ("pairgrasp.perception.camera", "pairgrasp.perception.visibility",
                  "pairgrasp.perception.completion",
                  "pairgrasp.method.pairs", "pairgrasp.method.scoring",
                  "pairgrasp.reach.collision")
_ARRAY = re.compile(r"^(readonly\s+)?(\w+)\[([^\]]*)\]$")
_DTYPES = {"float64": np.float64, "float32": np.float32, "int64": np.int64, "int32": np.int32,
           "bool_": np.bool_, "boolean": np.bool_}
_KERNELS: list["Kernel"] = []
_lock = threading.RLock()
_state: dict = {}               # "library": the loaded module, or None (JIT); "jit": installed


def kernel(returns: str | None = None, *args: str, **options):
    """Declare a numba kernel: ``returns`` and ``args`` are numba type strings (e.g.
    ``"float64[:, ::1]"``; ``"readonly float64[::1]"`` for an array the kernel only reads, which
    may be read-only); ``options`` are numba.njit's (``inline="always"`` for a helper that only
    other kernels call: it takes no signature and is compiled into its callers)."""
    def wrap(func):
        return Kernel(func, returns, args, options)
    return wrap


class Kernel:
    """One kernel: the Python function, its declared types and numba options. Calling it runs the
    ahead-of-time compiled code (or numba's JIT, see the module's docstring)."""

    def __init__(self, func, returns, args, options):
        if returns is not None and "inline" in options:
            raise ValueError(f"{func.__name__}: an inlined helper takes no signature")
        self.py_func = func
        self.returns = returns
        self.args = tuple(args)
        self.options = dict(options)
        self.__name__ = func.__name__
        self.__qualname__ = func.__qualname__
        self.__module__ = func.__module__
        self.__doc__ = func.__doc__
        self.__wrapped__ = func
        self._impl = None
        self.dispatcher = None
        _KERNELS.append(self)

    @property
    def exported(self) -> bool:
        return self.returns is not None

    @property
    def symbol(self) -> str:
        """Its name in the compiled module: the stage's module name and its own."""
        return f"{self.__module__.rsplit('.', 1)[-1]}_{self.__name__.lstrip('_')}"

    def numba_signature(self) -> str:
        return f"{_numba_type(self.returns)}({', '.join(_numba_type(a) for a in self.args)})"

    def __call__(self, *args):
        impl = self._impl
        if impl is None:
            impl = self._resolve()
        return impl(*args)

    def _resolve(self):
        with _lock:
            if self._impl is None:
                if not self.exported:
                    # a helper, compiled into the kernels that call it: called from Python it
                    # runs as Python (it does not switch every kernel to the JIT)
                    return self.dispatcher if _state.get("jit") else self.py_func
                lib = library()
                if lib is not None:
                    self._impl = _checked(getattr(lib, self.symbol), self)
                else:
                    _install_jit()
                    self._impl = self.dispatcher
        return self._impl

    def __repr__(self) -> str:
        return f"<kernel {self.__module__}.{self.__name__}>"


def _numba_type(spec: str) -> str:
    """numba's type string for ours ('readonly T[...]' becomes a read-only Array)."""
    m = _ARRAY.match(spec.strip())
    if not m or not m.group(1):
        return spec
    dims = [d.strip() for d in m.group(3).split(",")]
    layout = "C" if dims[-1] == "::1" else "A"
    return f"Array({m.group(2)}, {len(dims)}, '{layout}', readonly=True)"


def _array_checks(k: Kernel) -> list[tuple]:
    """(position, dtype, ndim, C order, may be read-only) of each array argument of ``k``."""
    out = []
    for i, spec in enumerate(k.args):
        m = _ARRAY.match(spec.strip())
        if m:
            dims = [d.strip() for d in m.group(3).split(",")]
            out.append((i, np.dtype(_DTYPES[m.group(2)]), len(dims), dims[-1] == "::1",
                        bool(m.group(1))))
    return out


def _checked(fn, k: Kernel):
    """``fn`` (the compiled ``k``) behind a check of its arrays: the compiled module reads any
    buffer it is given as the declared type. The array checked at a position in the previous
    call is not checked again (the search passes the same prepared arrays to every pair)."""
    checks = _array_checks(k)
    last = [None] * len(k.args)         # a reference, so that the identity test is sound
    ndarray = np.ndarray

    def call(*args):
        for i, dtype, ndim, c_order, readonly in checks:
            a = args[i]
            if a is last[i]:
                continue
            if (type(a) is not ndarray or (a.dtype is not dtype and a.dtype != dtype)
                    or a.ndim != ndim or (c_order and not a.flags.c_contiguous)
                    or (not readonly and not a.flags.writeable)):
                raise TypeError(f"kernel {k.__name__}: argument {i} must be a "
                                f"{'' if readonly else 'writeable '}{k.args[i]} array, got "
                                + (f"{a.dtype}, {a.ndim}-d, C order {a.flags.c_contiguous}, "
                                   f"writeable {a.flags.writeable}"
                                   if isinstance(a, ndarray) else type(a).__name__))
            last[i] = a
        return fn(*args)

    call.__name__ = k.__name__
    return call


def _kernel_modules():
    import importlib

    return [importlib.import_module(m) for m in KERNEL_MODULES]


def _install_jit(*, cache: bool = True, eager: bool = True) -> None:
    """Give every kernel its numba dispatcher and put the dispatchers in the kernel modules'
    globals, where numba looks up the functions a kernel calls."""
    if _state.get("jit"):
        return
    from ._common import _numba

    numba = _numba()
    modules = _kernel_modules()         # first: every kernel declared
    for k in _KERNELS:
        k.dispatcher = numba.njit(**k.options, cache=cache)(k.py_func)
    for module in modules:
        for name, value in list(vars(module).items()):
            if isinstance(value, Kernel):
                setattr(module, name, value.dispatcher)
    if eager:       # the declared signatures only, as the compiled library takes them
        for k in _KERNELS:
            if k.exported:
                k.dispatcher.compile(k.numba_signature())
                k.dispatcher.disable_compile()
    _state["jit"] = True


def _cpu() -> str:
    """The CPU's model and feature flags (the library is built for them)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor()
    keep = [line for line in text.split("\n\n", 1)[0].splitlines()
            if line.split(":")[0].strip() in ("vendor_id", "model name", "flags")]
    return "\n".join(keep)


def _code_key(code) -> tuple:
    """What a function's code object compiles from: its bytecode, names and constants (nested
    code objects alike), without line numbers; a stable stand-in for its source (marshal's bytes
    vary from process to process, and reading the source takes 2 ms per function)."""
    return (code.co_code, code.co_names, code.co_varnames, code.co_argcount,
            tuple(_code_key(c) if hasattr(c, "co_code") else repr(c) for c in code.co_consts))


def key() -> str:
    """The hash that names the library (see the module's docstring)."""
    _kernel_modules()
    h = hashlib.sha256()
    h.update(repr((FORMAT, sys.version, platform.machine(), np.__version__, _cpu())).encode())
    for k in sorted(_KERNELS, key=lambda k: (k.__module__, k.__name__)):
        code = k.py_func.__code__
        consts = {n: k.py_func.__globals__[n] for n in code.co_names
                  if isinstance(k.py_func.__globals__.get(n), (int, float, bool, str, tuple))}
        options = sorted((n, sorted(v) if isinstance(v, (set, frozenset)) else v)
                         for n, v in k.options.items())       # a set's order varies by process
        h.update(repr((k.__module__, k.__name__, k.returns, k.args, options,
                       sorted(consts.items()))).encode())
        h.update(repr(_code_key(code)).encode())
    return h.hexdigest()[:16]


def directory() -> Path:
    """Where the library is kept."""
    if os.environ.get("PAIRGRASP_KERNEL_DIR"):
        return Path(os.environ["PAIRGRASP_KERNEL_DIR"])
    here = Path(__file__).resolve().parent
    if os.access(here, os.W_OK):
        return here / "_compiled"
    cache = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(cache) / "pairgrasp"


def _path(k: str) -> Path:
    return directory() / f"kernels_{k}{importlib.machinery.EXTENSION_SUFFIXES[0]}"


def library():
    """The compiled library (built now if missing), or None: numba's JIT runs the kernels."""
    with _lock:
        if "library" not in _state:
            _state["library"] = _load()
        return _state["library"]


def _load():
    if os.environ.get("PAIRGRASP_KERNELS", "").lower() == "jit":
        return None
    k = key()
    path = _path(k)
    failed = path.with_suffix(".failed")
    if not path.exists() and not failed.exists():
        import subprocess

        print("pairgrasp: compiling kernels (first run only, about 30 s)", file=sys.stderr,
              flush=True)
        root = str(Path(__file__).resolve().parent.parent)     # this pairgrasp, installed or not
        env = {**os.environ, "PAIRGRASP_KERNEL_DIR": str(path.parent),
               "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)}
        run = subprocess.run([sys.executable, "-m", "pairgrasp.kernels", "--quiet"],
                             capture_output=True, text=True, env=env)
        if run.returncode != 0 or not path.exists():
            why = (run.stderr.strip().splitlines() or ["no library written"])[-1]
            if not failed.exists():     # the build's main() writes it, unless it crashed
                _remember_failure(failed, run.stderr)
            _warn(f"the kernels could not be compiled ahead of time ({why})")
    if not path.exists():
        return None
    try:
        spec = importlib.util.spec_from_file_location(f"kernels_{k}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except Exception as exc:        # e.g. built against another numpy
        _warn(f"the compiled kernels in {path} do not load ({exc})")
        return None
    return module


def _remember_failure(failed: Path, text: str) -> None:
    """Write why the build failed beside where the library would be: later runs go straight
    to the JIT (``python -m pairgrasp.kernels`` tries again)."""
    try:
        failed.parent.mkdir(parents=True, exist_ok=True)
        failed.write_text(text)
    except OSError:
        pass


def _warn(what: str) -> None:
    print(f"pairgrasp: warning: {what}; numba compiles them instead (retry: python -m "
          f"pairgrasp.kernels)", file=sys.stderr, flush=True)


def prepare(stream=None) -> None:
    """Have the kernels ready before planning: the compiled library loaded (built first when
    missing, which says so), or else numba's JIT, saying so when its cache is empty (the first
    run compiles every kernel)."""
    if library() is None and not jit_cached():
        print("pairgrasp: compiling kernels (first run only, about 10 s)",
              file=stream or sys.stderr, flush=True)


def jit_cached() -> bool:
    """Whether numba's on-disk cache holds compiled kernels of every kernel module (its index
    files, ``__pycache__/<module>.<kernel>-<line>.py<ver>.nbi`` beside the module, or under
    NUMBA_CACHE_DIR when that is set)."""
    tag = f"py{sys.version_info.major}{sys.version_info.minor}.nbi"
    root = os.environ.get("NUMBA_CACHE_DIR")
    for mod in (Path(m.__file__) for m in _kernel_modules()):
        found = Path(root).rglob(f"{mod.stem}.*{tag}") if root else \
            (mod.parent / "__pycache__").glob(f"{mod.stem}.*{tag}")
        if not any(found):
            return False
    return True


def toolchain_problem() -> str | None:
    """Why the library cannot be built here (no C compiler, no Python headers), or None."""
    import shutil
    import sysconfig

    cc = (os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(cc) is None:
        return f"no C compiler: {cc!r} not found"
    include = Path(sysconfig.get_paths()["include"])
    if not (include / "Python.h").exists():
        return f"no Python headers: {include / 'Python.h'} not found"
    return None


def build(*, verbose: bool = False) -> Path:
    """Compile every exported kernel into the library (nothing to do when it exists); RuntimeError
    when it cannot be built here."""
    import tempfile

    try:
        import fcntl
    except ImportError:         # pragma: no cover - not POSIX: no lock
        fcntl = None

    k = key()
    path = _path(k)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.parent / ".lock", "w") as lock:
        if fcntl is not None:
            fcntl.flock(lock, fcntl.LOCK_EX)      # another process may be building it
        if path.exists():
            return path
        problem = toolchain_problem()
        if problem:
            raise RuntimeError(problem)
        _install_jit(cache=False, eager=False)
        from numba.pycc import CC

        cc = CC(f"kernels_{k}")
        cc.target_cpu = "host"                    # what numba's JIT compiles for
        cc.verbose = verbose
        for kern in _KERNELS:
            if kern.exported:
                # a thin exported function that calls the kernel's own dispatcher, so that the
                # kernel is compiled with its own options
                names = ", ".join(f"a{i}" for i in range(len(kern.args)))
                scope = {"kernel": kern.dispatcher}
                exec(f"def {kern.symbol}({names}):\n    return kernel({names})\n", scope)
                cc.export(kern.symbol, kern.numba_signature())(scope[kern.symbol])
        with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
            cc.output_dir = tmp
            cc.compile()
            os.replace(Path(tmp) / path.name, path)
        suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
        ours = (suffix, Path(suffix).with_suffix(".failed").name)
        for old in path.parent.glob("kernels_*"):   # earlier kernels' (this Python's only)
            if old != path and old.name.endswith(ours):
                old.unlink(missing_ok=True)
    return path


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m pairgrasp.kernels",
                                 description="Compile pairgrasp's kernels ahead of time.")
    ap.add_argument("--quiet", action="store_true", help="print nothing on success")
    ap.add_argument("--verbose", action="store_true", help="show the compiler's commands")
    args = ap.parse_args(argv)
    try:
        path = build(verbose=args.verbose)
    except Exception as exc:        # one line, for the caller's warning
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        _remember_failure(_path(key()).with_suffix(".failed"), why)
        print(why, file=sys.stderr)
        return 1
    if not args.quiet:
        print(f"pairgrasp: kernels ready: {path}")
    return 0


if __name__ == "__main__":
    # the kernels register with the imported module, not with this __main__ copy of it
    from pairgrasp.kernels import main as _main

    sys.exit(_main())
