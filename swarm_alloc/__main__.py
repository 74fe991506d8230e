import sys

from swarm_alloc.cli import main

sys.exit(main())
