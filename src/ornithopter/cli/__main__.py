import sys

from ornithopter.cli import main

sys.exit(main())
