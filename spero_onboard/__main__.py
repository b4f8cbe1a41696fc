import sys

from spero_onboard.cli import main

sys.exit(main())
