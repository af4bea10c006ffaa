import sys

from amos.cli import main

sys.exit(main())
