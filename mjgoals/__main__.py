import sys

from mjgoals.cli import main

sys.exit(main())
