import sys

from mts_bringup.cli import main

sys.exit(main())
