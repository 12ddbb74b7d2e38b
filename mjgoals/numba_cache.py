"""numba's disk cache of mjgoals' compiled kernels, keyed on the package's sources.

numba keys a cached function on its own source file only (the ``.nbi`` index holds that file's
hash): a kernel that calls one from another module (``kernel.trial_step`` calls the predictor,
``run/fastloop.py`` inlines the agent's and the body's kernels) keeps running the old code
after the other module is edited. Here every mjgoals kernel is cached instead in a directory
named by a digest of *all* the package's files (every ``mjgoals/**/*.py`` and the package
data, :func:`source_files`), the Python, numba, llvmlite and NumPy versions and the numba
settings that change the generated code; the same digest is the index's source stamp. Any
edit anywhere in the package, or an upgrade, gives a new directory, hence a fresh compile;
old directories are pruned (:func:`prune`). See docs/compiled_cache.md.

Where (:func:`cache_root`): ``$MJGOALS_CACHE_DIR``, else ``$NUMBA_CACHE_DIR/mjgoals``, else
``$XDG_CACHE_HOME/mjgoals/numba`` (``~/.cache/mjgoals/numba``); where that is not writable (a
read-only ``$HOME``), a private directory under the system temp dir, with a warning. The
package directory itself is never written, so a read-only install (a wheel in a system
site-packages) works the same as an editable one.

How: a cache locator (numba's ``numba.core.caching`` locator protocol: ``from_function``,
``get_cache_path``, ``get_source_stamp``, ``get_disambiguator``) put first in numba's locator
list, answering for files inside this package only; every other library's kernels go on to
numba's own locators, untouched. That list is private to numba (``CacheImpl._locator_classes``,
the same from numba 0.60 to 0.68): :func:`install` checks its shape, and where it is not as
expected falls back to the documented ``NUMBA_CACHE_DIR``, set to the digest directory (then
the other libraries' kernels in this process are cached there too), with a warning. numba is
not imported for this: :func:`configure` installs the locator as soon as
``numba.core.caching`` is imported (or at once if it already is), so ``import mjgoals`` stays
light and the order of ``import numba`` / ``import mjgoals`` does not matter.
"""

from __future__ import annotations

import os
import re
import stat
import sys
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, MutableMapping
    from types import ModuleType

# hashlib, json, shutil and tempfile are imported where used: ``import mjgoals`` stays light

__all__ = [
    "CACHE_DIR_ENV",
    "KEEP_DAYS",
    "KEEP_RECENT",
    "MARKER",
    "CacheSettings",
    "CompileTime",
    "cache_root",
    "compile_timer",
    "configure",
    "current_settings",
    "install",
    "package_digest",
    "probe_writable",
    "prune",
    "settings",
    "source_files",
]

#: the environment variable that names the cache root (wins over everything else)
CACHE_DIR_ENV = "MJGOALS_CACHE_DIR"
#: the file that marks a digest directory as mjgoals' own (its mtime: the last use)
MARKER = "mjgoals-numba-cache.json"
#: a digest directory not used for this many days is removed
KEEP_DAYS = 14.0
#: at most this many digest directories are kept (the most recently used; none used in the
#: last hour is removed, so a run still going in another checkout keeps its own)
KEEP_RECENT = 8
MIN_AGE_S = 3600.0
DIGEST_CHARS = 16
DIGEST_RE = re.compile(f"[0-9a-f]{{{DIGEST_CHARS}}}")
#: the files numba and this module write in a digest directory (anything else: not ours)
OWN_FILE_RE = re.compile(
    r".+\.(nbi|nbc)(\.tmp\.[0-9a-f]+)?|"
    + re.escape(MARKER)
    + r"|\."
    + re.escape(MARKER)
    + r"\.\d+\.tmp"
)
CACHING_MODULE = "numba.core.caching"
#: numba settings that change the generated code but not numba's own index key
CODEGEN_SETTINGS = (
    "BOUNDSCHECK",
    "OPT",
    "LOOP_VECTORIZE",
    "SLP_VECTORIZE",
    "ENABLE_AVX",
    "DEBUGINFO_DEFAULT",
    "CPU_NAME",
    "CPU_FEATURES",
    "USING_SVML",
)
PACKAGE_DIR = Path(__file__).resolve().parent


class CacheSettings(NamedTuple):
    """Where this process caches mjgoals' kernels: ``directory = root / digest``."""

    root: Path
    digest: str
    directory: Path
    package_dir: Path
    versions: dict[str, str]


def probe_writable(path: Path) -> bool:
    """Whether a file can be created in ``path`` (made if missing), the way numba checks."""
    import tempfile

    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError:
        return False
    return True


def source_files(package_dir: Path) -> list[Path]:
    """Every file of the package a kernel can depend on, in a fixed order: the ``*.py``
    sources and the package data (the MJCF body, the benchmark's targets: a kernel may hold a
    constant read from them), not ``__pycache__``, dot files or editor backups (``*~``)."""
    out = []
    for dirpath, dirnames, filenames in os.walk(package_dir):
        dirnames[:] = [d for d in dirnames if d != "__pycache__" and not d.startswith(".")]
        for name in filenames:
            if not (name.startswith(".") or name.endswith(("~", ".pyc", ".pyo"))):
                out.append(Path(dirpath, name))
    return sorted(out, key=lambda p: p.relative_to(package_dir).parts)


def package_digest(package_dir: Path, *, extra: Iterable[str] = ()) -> str:
    """A hex digest (:data:`DIGEST_CHARS` long) of :func:`source_files` (each one's path
    relative to the package, and its bytes) and of the strings in ``extra``."""
    import hashlib

    h = hashlib.sha256()
    for path in source_files(package_dir):
        data = path.read_bytes()
        h.update(f"{path.relative_to(package_dir).as_posix()}\0{len(data)}\0".encode())
        h.update(data)
    for item in extra:
        h.update(f"\1{item}".encode())
    return h.hexdigest()[:DIGEST_CHARS]


def toolchain_versions() -> dict[str, str]:
    """The versions and numba settings the cached machine code depends on (imports numba)."""
    import llvmlite
    import numba
    import numpy
    from numba.core import config

    out = {
        "python": sys.version,
        "implementation": sys.implementation.cache_tag or sys.implementation.name,
        "numba": numba.__version__,
        "llvmlite": llvmlite.__version__,
        "numpy": numpy.__version__,
    }
    for name in CODEGEN_SETTINGS:
        out[f"numba.{name}"] = repr(getattr(config, name, None))
    return out


def private_temp_dir() -> Path | None:
    """``<tempdir>/mjgoals-numba-<uid>``, made ``0o700`` and checked to be this user's own and
    not a symlink (a cache another user could write would be loaded as code); else a fresh
    private directory (``mkdtemp``: nothing kept across runs); None if neither can be made."""
    import tempfile

    base = Path(tempfile.gettempdir())
    uid = os.getuid() if hasattr(os, "getuid") else None
    path = base / f"mjgoals-numba-{uid if uid is not None else 'user'}"
    try:
        path.mkdir(mode=0o700, exist_ok=True)
        st = path.lstat()
        if (
            stat.S_ISDIR(st.st_mode)
            and (uid is None or st.st_uid == uid)
            and not st.st_mode & 0o077
            and probe_writable(path)
        ):
            return path
    except OSError:
        pass
    try:
        return Path(tempfile.mkdtemp(prefix="mjgoals-numba-"))
    except OSError:
        return None


def cache_root(
    *,
    environ: MutableMapping[str, str] | None = None,
    writable: Callable[[Path], bool] = probe_writable,
    temp_dir: Callable[[], Path | None] = private_temp_dir,
) -> Path | None:
    """The directory the digest directories live in (see the module docstring for the order);
    a warning and a private temp directory if the chosen one is not writable; None (with a
    warning) if nothing is."""
    env = os.environ if environ is None else environ
    if env.get(CACHE_DIR_ENV):
        chosen = Path(env[CACHE_DIR_ENV]).expanduser()
        source = f"${CACHE_DIR_ENV}"
    elif env.get("NUMBA_CACHE_DIR"):
        chosen = Path(env["NUMBA_CACHE_DIR"]).expanduser() / "mjgoals"
        source = "$NUMBA_CACHE_DIR"
    else:
        home = env.get("HOME") or os.path.expanduser("~")
        chosen = Path(env.get("XDG_CACHE_HOME") or Path(home) / ".cache") / "mjgoals" / "numba"
        source = "the user cache directory"
    if writable(chosen):
        return chosen
    fallback = temp_dir()
    if fallback is not None:
        warnings.warn(
            f"mjgoals: {chosen} ({source}) is not writable; numba caches compiled kernels in "
            f"{fallback}",
            RuntimeWarning,
            stacklevel=2,
        )
        return fallback
    warnings.warn(
        f"mjgoals: no writable directory for numba's cache ({chosen}, temp); set "
        f"{CACHE_DIR_ENV} to a writable directory",
        RuntimeWarning,
        stacklevel=2,
    )
    return None


def settings(
    *,
    package_dir: Path = PACKAGE_DIR,
    environ: MutableMapping[str, str] | None = None,
    versions: dict[str, str] | None = None,
) -> CacheSettings | None:
    """The cache settings for ``package_dir`` (None: no writable root). Imports numba unless
    ``versions`` are given."""
    root = cache_root(environ=environ)
    if root is None:
        return None
    versions = toolchain_versions() if versions is None else versions
    digest = package_digest(package_dir, extra=[f"{k}={v}" for k, v in sorted(versions.items())])
    return CacheSettings(
        root=root,
        digest=digest,
        directory=root / digest,
        package_dir=package_dir,
        versions=versions,
    )


def has_own_marker(path: Path) -> bool:
    """Whether ``path`` holds a :data:`MARKER` file (not a symlink) written by this module."""
    import json

    marker = path / MARKER
    if marker.is_symlink() or not marker.is_file():
        return False
    try:
        info = json.loads(marker.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(info, dict) and info.get("written_by") == __name__


def holds_only_cache_files(path: Path) -> bool:
    """Whether everything under ``path`` is numba's index and data files or the marker, in
    real subdirectories (no symlink anywhere)."""
    for dirpath, dirnames, filenames in os.walk(path):
        if any(Path(dirpath, d).is_symlink() for d in dirnames):
            return False
        if not all(OWN_FILE_RE.fullmatch(f) for f in filenames):
            return False
    return True


def is_own_directory(path: Path) -> bool:
    """Whether ``path`` is provably a digest directory written by this module: a real
    directory (no symlink) named by a digest, holding :data:`MARKER`, and nothing but numba's
    index and data files and subdirectories of the same (the package's subpackages)."""
    if path.is_symlink() or not path.is_dir() or not DIGEST_RE.fullmatch(path.name):
        return False
    return has_own_marker(path) and holds_only_cache_files(path)


def last_used(root: Path, *, keep: Path | None) -> list[tuple[float, Path]]:
    """(last use, path) of the digest directories under ``root`` proved ours, but ``keep``;
    the most recently used first."""
    try:
        candidates = [p for p in root.iterdir() if p != keep and is_own_directory(p)]
    except OSError:
        return []
    used = []
    for p in candidates:
        try:
            used.append(((p / MARKER).stat().st_mtime, p))
        except OSError:
            continue
    return sorted(used, reverse=True)


def prune(
    root: Path,
    *,
    keep: Path | None = None,
    now: float | None = None,
    keep_days: float = KEEP_DAYS,
    keep_recent: int = KEEP_RECENT,
) -> list[Path]:
    """Remove the digest directories under ``root`` not used for ``keep_days`` days, and
    those beyond the ``keep_recent`` most recently used that were not used in the last hour;
    only directories :func:`is_own_directory` proves ours, never ``keep``. Returns those
    removed."""
    import shutil

    now = time.time() if now is None else now
    removed = []
    first_rank = 0 if keep is None else 1  # ``keep`` counts as the most recent
    for rank, (mtime, path) in enumerate(last_used(root, keep=keep), start=first_rank):
        age = now - mtime
        if age > keep_days * 86400 or (rank >= keep_recent and age > MIN_AGE_S):
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    return removed


def prepare(cfg: CacheSettings) -> None:
    """Make ``cfg.directory`` with its marker (or mark it used now); prune old ones when it
    is new. Errors (a read-only shared cache) are ignored: numba then just cannot save."""
    import json

    marker = cfg.directory / MARKER
    try:
        if marker.is_file():
            os.utime(marker)
            return
        cfg.directory.mkdir(parents=True, exist_ok=True)
        info = {
            "written_by": __name__,
            "package_dir": str(cfg.package_dir),
            "digest": cfg.digest,
            "versions": cfg.versions,
        }
        tmp = marker.with_name(f".{MARKER}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(info, indent=1) + "\n")
        os.replace(tmp, marker)
    except OSError:
        return
    prune(cfg.root, keep=cfg.directory)


def make_locator(
    caching: ModuleType,
    *,
    package_dir: Path = PACKAGE_DIR,
    environ: MutableMapping[str, str] | None = None,
) -> type:
    """The locator class for ``package_dir``'s functions (a subclass of numba's
    ``_CacheLocator``); its settings are computed at the first mjgoals function it sees."""
    base = caching._CacheLocator
    found: dict[str, CacheSettings | None] = {}

    def current() -> CacheSettings | None:
        if "cfg" not in found:
            cfg = settings(package_dir=package_dir, environ=environ)
            if cfg is not None:
                prepare(cfg)
            found["cfg"] = cfg
        return found["cfg"]

    class SourceKeyedLocator(base):  # type: ignore[misc, valid-type]
        """numba cache locator: a function of the package, cached in the digest directory."""

        mjgoals_package_dir = package_dir
        mjgoals_settings = staticmethod(current)

        def __init__(self, py_func: Any, py_file: str, cfg: CacheSettings, rel: Path) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._stamp = cfg.digest
            self._cache_path = str(cfg.directory.joinpath(*rel.parent.parts))

        def get_cache_path(self) -> str:
            return self._cache_path

        def get_source_stamp(self) -> str:
            return self._stamp

        def get_disambiguator(self) -> str:
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> SourceKeyedLocator | None:
            try:
                rel = Path(os.path.realpath(py_file)).relative_to(package_dir)
            except ValueError:
                return None  # another library's function: numba's own locators
            cfg = current()
            if cfg is None or not os.path.exists(py_file):
                return None
            self = cls(py_func, py_file, cfg, rel)
            try:
                self.ensure_cache_path()
            except OSError:
                return None
            return self

    return SourceKeyedLocator


def is_own_locator(cls: object) -> bool:
    return getattr(cls, "mjgoals_package_dir", None) is not None


def locator_list(caching: ModuleType) -> list | None:
    """numba's list of locator classes, if it has the shape this module was written for
    (numba 0.60 to 0.68): a list of classes, and a ``_CacheLocator`` base with the locator
    protocol's abstract methods; else None."""
    classes = getattr(getattr(caching, "CacheImpl", None), "_locator_classes", None)
    base = getattr(caching, "_CacheLocator", None)
    protocol = {"get_cache_path", "get_source_stamp", "get_disambiguator"}
    if not (isinstance(classes, list) and all(isinstance(c, type) for c in classes)):
        return None
    if not (isinstance(base, type) and protocol <= set(getattr(base, "__abstractmethods__", ()))):
        return None
    return classes


def install(
    caching: ModuleType,
    *,
    package_dir: Path = PACKAGE_DIR,
    environ: MutableMapping[str, str] | None = None,
) -> str:
    """Put the package's locator first in numba's locator list (replacing one installed
    before); where that list is not as expected, fall back to ``NUMBA_CACHE_DIR``. Returns
    ``"locator"``, ``"NUMBA_CACHE_DIR"`` or ``"none"`` (no writable directory)."""
    classes = locator_list(caching)
    if classes is None:
        return install_cache_dir(caching, package_dir=package_dir, environ=environ)
    classes[:] = [c for c in classes if not is_own_locator(c)]
    classes.insert(0, make_locator(caching, package_dir=package_dir, environ=environ))
    if getattr(getattr(caching, "config", None), "CACHE_LOCATOR_CLASSES", ""):
        warnings.warn(
            "mjgoals: NUMBA_CACHE_LOCATOR_CLASSES is set, so numba does not key the cache "
            "of mjgoals' kernels on the package's sources (docs/compiled_cache.md)",
            RuntimeWarning,
            stacklevel=2,
        )
    return "locator"


def install_cache_dir(
    caching: ModuleType,
    *,
    package_dir: Path = PACKAGE_DIR,
    environ: MutableMapping[str, str] | None = None,
) -> str:
    """The fallback of :func:`install`: ``NUMBA_CACHE_DIR`` set to the digest directory (then
    every numba cache of the process goes there), with a warning."""
    env = os.environ if environ is None else environ
    cfg = settings(package_dir=package_dir, environ=environ, versions=fallback_versions())
    if cfg is None:
        return "none"
    prepare(cfg)
    env["NUMBA_CACHE_DIR"] = str(cfg.directory)
    env.setdefault(CACHE_DIR_ENV, str(cfg.root))  # a child process: the same root, not nested
    reload = getattr(getattr(caching, "config", None), "reload_config", None)
    if callable(reload) and environ is None:
        reload()
    warnings.warn(
        f"mjgoals: numba's cache locators are not as expected; every numba cache in this "
        f"process goes to {cfg.directory} (NUMBA_CACHE_DIR)",
        RuntimeWarning,
        stacklevel=3,
    )
    return "NUMBA_CACHE_DIR"


def fallback_versions() -> dict[str, str]:
    """The versions in the digest, read without importing numba (it may be mid-import)."""
    from importlib import metadata

    out = {"python": sys.version}
    for dist in ("numba", "llvmlite", "numpy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "?"
    return out


class AfterImport:
    """A one-shot import hook (a ``sys.meta_path`` finder): once ``name`` has been executed,
    call ``then(module)``."""

    def __init__(self, name: str, then: Callable[[ModuleType], object]) -> None:
        self.name = name
        self.then = then

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        if fullname != self.name:
            return None
        if self in sys.meta_path:
            sys.meta_path.remove(self)
        import importlib.util

        spec = importlib.util.find_spec(fullname)
        if spec is None or spec.loader is None:
            return spec
        spec.loader = ThenLoader(spec.loader, self.then)
        return spec


class ThenLoader:
    """Wraps a loader: executes the module, restores the real loader on it, calls ``then``."""

    def __init__(self, loader: Any, then: Callable[[ModuleType], object]) -> None:
        self.loader = loader
        self.then = then

    def create_module(self, spec: Any) -> ModuleType | None:
        return self.loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self.loader.exec_module(module)
        module.__loader__ = self.loader
        if getattr(module, "__spec__", None) is not None:
            module.__spec__.loader = self.loader
        self.then(module)


def safe_install(caching: ModuleType) -> None:
    """:func:`install`, never breaking numba's import: a failure is one warning."""
    try:
        install(caching)
    except Exception as e:  # noqa: BLE001  (numba must import whatever happens here)
        warnings.warn(
            f"mjgoals: could not key numba's cache on the package's sources ({e!r}); after "
            "editing mjgoals, clear the cache (docs/compiled_cache.md)",
            RuntimeWarning,
            stacklevel=2,
        )


def configure() -> None:
    """Install the locator now if numba's caching module is loaded, else as soon as it is."""
    if CACHING_MODULE in sys.modules:
        safe_install(sys.modules[CACHING_MODULE])
    elif not any(isinstance(f, AfterImport) and f.name == CACHING_MODULE for f in sys.meta_path):
        sys.meta_path.insert(0, AfterImport(CACHING_MODULE, safe_install))


def current_settings() -> CacheSettings | None:
    """The settings of the locator installed in this process (imports numba; None if the
    locator is not installed or no directory is writable)."""
    import numba.core.caching as caching

    for cls in getattr(getattr(caching, "CacheImpl", None), "_locator_classes", []):
        if is_own_locator(cls):
            return cls.mjgoals_settings()
    return None


class CompileTime:
    """What :func:`compile_timer` measured: ``seconds`` (wall) numba spent compiling kernels
    or loading them from the cache inside the block."""

    def __init__(self, listener: Any = None) -> None:
        self.listener = listener

    @property
    def seconds(self) -> float:
        done = self.listener is not None and self.listener.done
        return float(self.listener.duration) if done else 0.0


def compile_timer() -> Any:
    """A context manager giving a :class:`CompileTime`: the wall seconds numba holds its
    compiler lock inside the block (every compile and every load from the disk cache; numba's
    event API, ``numba.core.event``), so a run's speed can exclude them::

        with compile_timer() as ct:
            loop()
        speed = timesteps / (wall - ct.seconds)

    Imports numba. Where that API is missing, ``seconds`` stays 0.0."""
    import contextlib

    try:
        from numba.core import event
    except ImportError:
        return contextlib.nullcontext(CompileTime())
    listener = event.TimingListener()

    @contextlib.contextmanager
    def timing():
        with event.install_listener("numba:compiler_lock", listener):
            yield CompileTime(listener)

    return timing()
