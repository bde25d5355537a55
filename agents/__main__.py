"""`python -m agents --id I ...`: one robot's agent process (see agents/process.py)."""

import sys

from agents.process import main

sys.exit(main())
