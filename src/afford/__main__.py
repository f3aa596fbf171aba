import sys

from afford.cli.main import main

sys.exit(main())
