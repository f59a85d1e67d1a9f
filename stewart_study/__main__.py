import sys

from stewart_study.cli import main

sys.exit(main())
