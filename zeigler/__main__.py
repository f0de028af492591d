import sys

from zeigler.cli import main

sys.exit(main())
