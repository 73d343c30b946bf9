"""`python -m unified_net ...` (also what torchrun runs: `torchrun -m unified_net train ...`)."""

import sys

from unified_net.cli.main import main

sys.exit(main())
