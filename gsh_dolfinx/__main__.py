"""python3 -m gsh_dolfinx, the same as the `gsh` command."""

import sys

from .cli import main

sys.exit(main())
