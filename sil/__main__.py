import sys

from sil.launcher import main

sys.exit(main())
