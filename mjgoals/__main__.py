import sys


def _interrupted(exc: BaseException) -> bool:
    # Ctrl-C inside a compiled extension's initialisation (mujoco, numba) surfaces as an
    # ImportError whose cause chain holds the KeyboardInterrupt.
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return False


try:
    from mjgoals.cli import main
except (KeyboardInterrupt, ImportError) as exc:  # Ctrl-C while the package imports
    if not _interrupted(exc):
        raise
    print("mjgoals: interrupted", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
