"""A writable cache for numba's compiled kernels, chosen before numba is imported.

numba caches next to the source (``mjgoals/*/__pycache__``) or, failing that, in the user's
cache directory (``$XDG_CACHE_HOME`` or ``~/.cache``). Where neither is writable (a read-only
install and a read-only ``$HOME``) a kernel with ``cache=True`` would fail at import; then the
cache goes to a private directory under the system temp dir, with a warning.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from collections.abc import Callable, MutableMapping
from pathlib import Path


def probe_writable(path: Path) -> bool:
    """Whether a file can be created in ``path`` (made if missing), the way numba checks."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError:
        return False
    return True


def configure(
    *,
    package_dir: Path | None = None,
    environ: MutableMapping[str, str] | None = None,
    writable: Callable[[Path], bool] = probe_writable,
) -> str | None:
    """Set ``NUMBA_CACHE_DIR`` if neither the package nor the user cache is writable;
    return the directory chosen (None: numba's own choice works, or the user set one)."""
    env = os.environ if environ is None else environ
    if env.get("NUMBA_CACHE_DIR"):
        return None
    pkg = package_dir or Path(__file__).resolve().parent
    if all(writable(pkg / sub / "__pycache__") for sub in ("agent", "body")):
        return None
    home = env.get("HOME") or os.path.expanduser("~")
    user = Path(env.get("XDG_CACHE_HOME") or Path(home) / ".cache") / "numba"
    if writable(user):
        return None
    fallback = Path(tempfile.gettempdir()) / f"mjgoals-numba-{os.getuid()}"
    if writable(fallback):
        env["NUMBA_CACHE_DIR"] = str(fallback)
        warnings.warn(
            f"mjgoals: neither {pkg} nor {user.parent} is writable; numba caches compiled "
            f"kernels in {fallback}",
            RuntimeWarning,
            stacklevel=2,
        )
        return str(fallback)
    warnings.warn(
        "mjgoals: no writable directory for numba's cache (package, $HOME, temp); set "
        "NUMBA_CACHE_DIR to a writable directory",
        RuntimeWarning,
        stacklevel=2,
    )
    return None


configure()
