"""numba kernels that a run only loads from numba's on-disk cache, never compiles.

The Riccati recursion (:mod:`~gpcbench.control.riccati_kernel`), the model stages
(:mod:`~gpcbench.control.sample_kernel`) and the constrained solve
(:mod:`~gpcbench.control.qp_kernel`) are compiled once per installation (``make install``
and ``make bench`` call :meth:`KernelCache.compile`, seconds each) and loaded in a run by
:meth:`KernelCache.load`, which gives None when the cache is absent or stale so that the
caller keeps its uncompiled path. Importing numba (about 0.3 s and 50 MB) happens only there.
"""

from __future__ import annotations

import importlib
import os
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

__all__ = ["KernelCache", "load_cached"]

_HERE = Path(__file__).resolve().parent


def load_cached(disp: Any, sig: tuple[Any, ...]) -> bool:
    """Add the cached overload of `sig` to the dispatcher; False (nothing done) on a cache miss.

    What ``Dispatcher.compile`` does on a cache hit (numba 0.60-0.68), without its fall-through
    to compiling on a miss. On any other numba the kernel is treated as not cached.
    """
    try:
        from numba.core.compiler_lock import global_compiler_lock

        with global_compiler_lock:
            cres = disp._cache.load_overload(sig, disp.targetctx)
            if cres is None:
                return False
            if not cres.objectmode:
                disp.targetctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])
            disp.add_overload(cres)
    except (AttributeError, TypeError):  # pragma: no cover - another numba's internals
        return False
    disp.disable_compile()  # a call with other argument types raises instead of compiling
    return True


class KernelCache:
    """One module of numba kernels, loaded only from numba's on-disk cache or compiled on request.

    Parameters
    ----------
    module : str
        Dotted name of the kernel module (``gpcbench.control.<name>``, in this folder).
    signatures : callable
        ``signatures(module) -> {kernel name: numba argument types}``; called after the import.
    index : str
        Glob, in the module's ``__pycache__``, of the cache index whose presence says the
        kernels were compiled (``"riccati_kernel.recursion-*.nbi"``).
    sources : tuple of Path, optional
        Files the kernels are compiled from besides the module's own (numba checks only that
        one): an index older than any of them is stale (not loaded, removed by :meth:`compile`).

    Examples
    --------
    >>> from gpcbench.control.riccati import KERNELS
    >>> _ = KERNELS.compile()   # seconds once per installation, then numba's cache
    >>> KERNELS.load().__name__
    'gpcbench.control.riccati_kernel'
    """

    def __init__(self, module: str, signatures: Callable[[ModuleType], dict[str, tuple[Any, ...]]], index: str,
                 sources: tuple[Path, ...] = ()) -> None:
        self.module, self.signatures, self.index = module, signatures, index
        self.sources = (_HERE / f"{module.rsplit('.', 1)[1]}.py", *sources)
        #: The loaded module, False once it is known to be neither compiled nor cached.
        self.loaded: ModuleType | bool | None = None

    def state(self) -> bool | None:
        """Whether the cache is there (True), absent (False) or older than a source (None); no numba import."""
        if os.environ.get("NUMBA_CACHE_DIR"):
            return True  # numba decides where; let it look
        index = list((_HERE / "__pycache__").glob(self.index))
        if not index:
            return False
        newest = max(p.stat().st_mtime for p in self.sources)
        return True if min(p.stat().st_mtime for p in index) >= newest else None

    def load(self) -> ModuleType | None:
        """Return the module with its kernels loaded from the cache, or None; never compiles.

        The first call of a process decides (and imports numba if the cache is there).
        """
        if self.loaded is None:
            self.loaded = False
            if self.state():
                mod = importlib.import_module(self.module)
                if all(load_cached(getattr(mod, name), sig) for name, sig in self.signatures(mod).items()):
                    self.loaded = mod
        return self.loaded if isinstance(self.loaded, ModuleType) else None

    def compile(self) -> float:
        """Compile the kernels into numba's cache (or load them) and return the seconds (0: loaded)."""
        t0 = time.perf_counter()
        if isinstance(self.loaded, ModuleType):
            return 0.0
        if self.state() is None:
            stem = self.module.rsplit(".", 1)[1]
            for stale in (_HERE / "__pycache__").glob(f"{stem}.*"):
                stale.unlink()
        mod = importlib.import_module(self.module)
        with warnings.catch_warnings():
            # numba's note that a matrix product of views copies them (a few hundred bytes)
            warnings.filterwarnings("ignore", message=r".* is faster on contiguous arrays")
            for name, sig in self.signatures(mod).items():
                disp = getattr(mod, name)
                disp.compile(sig)
                disp.disable_compile()
        self.loaded = mod
        return time.perf_counter() - t0
