"""`python -m physics_server --config FILE ...`: the physics server process (physics_server/server.py)."""

import sys

from physics_server.server import main

sys.exit(main())
