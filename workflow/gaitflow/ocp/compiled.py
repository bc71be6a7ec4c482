"""Compiled NLP functions for IPOPT, cached on disk under a key of the NLP's content.

:func:`compiled_nlp_library` turns an ``nlpsol`` problem (MX graph of mapped per-node SX
functions) into a shared library with ``nlp_f``, ``nlp_g``, ``nlp_grad_f``, ``nlp_jac_g`` and
``nlp_hess_l`` (CasADi's code generation of the solver's dependencies, compiled with the system C
compiler), which ``ca.nlpsol(name, "ipopt", path, opts)`` loads.

The key is the SHA-256 of the serialized NLP function (objective and constraints of the decision
variables and parameters: every per-node function, the mesh, the scheme and the scaling are in
it), the CasADi version, the compiler command and :data:`ENGINE_VERSION`; it is computed before
any derivative is taken, so that a cached build costs the symbolic model and the hash only. The
library is written to a temporary file and renamed into place (atomic on one file system), so
parallel jobs never load a half-written library; two jobs building the same key both compile and
the last rename wins, with identical content.

Cache directory: ``$GAITFLOW_CACHE_DIR`` or ``~/.cache/gaitflow/casadi`` (outside git). Without
a C compiler (or with ``GAITFLOW_COMPILE=0``) callers fall back to CasADi's virtual machine.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import casadi as ca

__all__ = ["CFLAGS", "ENGINE_VERSION", "cache_dir", "compiled_nlp_library", "compiler", "nlp_key"]

log = logging.getLogger(__name__)

#: Bump when the generated functions change for the same NLP (the key also hashes the source of
#: this module and of :mod:`gaitflow.ocp.transcription`, which assemble them).
ENGINE_VERSION = "1"
#: Compiler flags. Measured on torque-driven track_2d (25 Hermite-Simpson intervals, 2.3 MB of C,
#: gcc 12, CPU s): -O0 compiles in 1.5 s, -O1 in 7.9 s, -O2 in 13.9 s (register allocation of the
#: long straight-line node derivatives dominates); -O1 evaluates the Jacobian and Hessian 2x faster
#: than -O0 (0.57 / 0.86 ms against 1.15 / 1.69 ms), which is < 0.1 s over a solve's ~100
#: iterations: -O0 wins until a problem is re-solved hundreds of times. ``$GAITFLOW_CFLAGS``
#: overrides (e.g. "-O1" for long IOC runs); it is part of the key.
CFLAGS: tuple[str, ...] = tuple(os.environ.get("GAITFLOW_CFLAGS", "-O0").split())

_SOURCES = ("compiled.py", "transcription.py")


@functools.cache
def _source_digest() -> str:
    """The engine's source as imported (read once: a process keys its libraries by the code it runs)."""
    h = hashlib.sha256()
    for name in _SOURCES:
        h.update((Path(__file__).parent / name).read_bytes())
    return h.hexdigest()


def cache_dir() -> Path:
    """``$GAITFLOW_CACHE_DIR`` or ``~/.cache/gaitflow/casadi``."""
    env = os.environ.get("GAITFLOW_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "gaitflow" / "casadi"


def compiler() -> str | None:
    """The C compiler (``$CC``, else gcc/cc on the path), or None (also with ``GAITFLOW_COMPILE=0``)."""
    if os.environ.get("GAITFLOW_COMPILE", "1").strip().lower() in ("0", "false", "no", "off"):
        return None
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def nlp_key(nlp_function: ca.Function, extra: Sequence[str] = ()) -> str:
    """SHA-256 of the serialized NLP function, CasADi's version, the compile flags, the engine's
    source and ``extra``."""
    h = hashlib.sha256()
    for part in (ENGINE_VERSION, ca.__version__, " ".join(CFLAGS), _source_digest(), *extra):
        h.update(part.encode())
        h.update(b"\0")
    h.update(nlp_function.serialize().encode())
    return h.hexdigest()


#: The library's C files: IPOPT's functions in groups that share their dependencies (the values
#: and first derivatives of the cost, the constraint Jacobian, the Lagrangian Hessian), compiled in
#: parallel (the Hessian's file is the largest).
GROUPS: tuple[tuple[str, ...], ...] = (("nlp", "nlp_f", "nlp_g", "nlp_grad_f", "nlp_grad"), ("nlp_jac_g",),
                                       ("nlp_hess_l",))


def _jobs() -> int:
    env = os.environ.get("GAITFLOW_COMPILE_JOBS")
    return max(1, int(env)) if env else max(1, min(len(GROUPS), len(os.sched_getaffinity(0))))


def compiled_nlp_library(functions: Callable[[], Mapping[str, ca.Function]], key: str, *,
                         directory: Path | None = None, cc: str | None = None) -> tuple[Path, bool, dict]:
    """The shared library of the NLP's functions for IPOPT under ``key``: (path, cached, timings).

    On a cache miss ``functions()`` gives the functions to compile (``nlp``, ``nlp_f``, ``nlp_g``,
    ``nlp_grad_f``, ``nlp_grad``, ``nlp_jac_g``, ``nlp_hess_l``: the names ``nlpsol`` looks for in
    a library), generated as one C file per group of :data:`GROUPS` (each with its own prefix for
    internal symbols), compiled by ``cc`` with :data:`CFLAGS` in parallel (``$GAITFLOW_COMPILE_JOBS``,
    default: one per available core) and linked; timings then has ``codegen_s``, ``compile_s``
    (wall time of compiling and linking) and ``source_mb``."""
    directory = Path(directory) if directory is not None else cache_dir()
    library = directory / f"nlp_{key[:40]}.so"
    if library.exists():
        return library, True, {}
    cc = cc or compiler()
    if cc is None:
        raise RuntimeError("no C compiler")
    fns = dict(functions())
    directory.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    with tempfile.TemporaryDirectory(dir=directory, prefix=".build-") as tmp:
        start = time.perf_counter()
        sources = []
        for i, group in enumerate(GROUPS):
            names = [n for n in group if n in fns]
            if not names:
                continue
            gen = ca.CodeGenerator(f"nlp_{key[:16]}_{i}.c", {"with_header": False})
            for n in names:
                gen.add(fns.pop(n))
            sources.append(Path(gen.generate(tmp + os.sep)))
        if fns:
            raise ValueError(f"functions outside the library's groups: {sorted(fns)}")
        timings["codegen_s"] = time.perf_counter() - start
        timings["source_mb"] = sum(src.stat().st_size for src in sources) / 1e6
        if os.environ.get("GAITFLOW_KEEP_SOURCE"):  # debugging: keep the generated C
            for src in sources:
                shutil.copyfile(src, Path(os.environ["GAITFLOW_KEEP_SOURCE"]) / src.name)
        start = time.perf_counter()
        objects = [src.with_suffix(".o") for src in sources]
        pending = sorted(zip(sources, objects, strict=True), key=lambda so: -so[0].stat().st_size)
        running: list[tuple[subprocess.Popen, Path]] = []
        failures = []
        while pending or running:
            while pending and len(running) < _jobs():
                src, obj = pending.pop(0)
                running.append((subprocess.Popen([cc, *CFLAGS, "-fPIC", "-c", str(src), "-o", str(obj)],
                                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True), src))
            proc, src = running.pop(0)
            _, err = proc.communicate()
            if proc.returncode != 0:
                failures.append(f"{src.name}: {err[-4000:]}")
        if failures:
            raise RuntimeError("compiling the NLP failed:\n" + "\n".join(failures))
        partial = Path(tmp) / "nlp.so"
        result = subprocess.run([cc, "-shared", *map(str, objects), "-o", str(partial), "-lm"],
                                capture_output=True, text=True, check=False)
        if result.returncode != 0:
            raise RuntimeError(f"linking the NLP library failed:\n{result.stderr[-4000:]}")
        timings["compile_s"] = time.perf_counter() - start
        fd, staged = tempfile.mkstemp(dir=directory, prefix=f".{library.stem}-", suffix=".so")
        os.close(fd)
        shutil.copyfile(partial, staged)
        os.chmod(staged, 0o755)
        os.replace(staged, library)  # atomic: readers see no file or the whole new one
    log.info("compiled NLP library %s (codegen %.1f s, compile %.1f s, %.1f MB of C)", library.name,
             timings["codegen_s"], timings["compile_s"], timings["source_mb"])
    return library, False, timings
