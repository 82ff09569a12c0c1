import sys

from sil_tools.command import main

sys.exit(main())
