import sys

from quadsitl.cli import main

sys.exit(main())
