import sys

from vids.cli import main

sys.exit(main())
