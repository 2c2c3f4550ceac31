"""``python -m mpiforce`` (and ``python -m mpi4py -m mpiforce`` under mpirun)."""

from .cli import exit_process, main

exit_process(main())
