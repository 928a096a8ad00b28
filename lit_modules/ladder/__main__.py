import sys

from lit_modules.ladder.cli import main

sys.exit(main())
