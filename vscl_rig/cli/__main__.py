import sys

from vscl_rig.cli import main

sys.exit(main())
