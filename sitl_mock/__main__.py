"""``python -m sitl_mock``: see :mod:`sitl_mock.cli`."""

import sys

from sitl_mock.cli import main

sys.exit(main())
