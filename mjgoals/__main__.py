import sys

try:
    from mjgoals.cli import main
except KeyboardInterrupt:  # Ctrl-C while the package imports
    print("mjgoals: interrupted", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
