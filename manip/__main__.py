import sys

from manip.cli import main

sys.exit(main())
