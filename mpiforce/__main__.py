"""``python -m mpiforce`` (and ``python -m mpi4py -m mpiforce`` under mpirun)."""

import sys

from .cli import main

sys.exit(main())
