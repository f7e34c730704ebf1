"""`python -m screwrail.demo`."""

import sys

from screwrail.demo import main

sys.exit(main())
