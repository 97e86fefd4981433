"""``python -m learig`` is the ``learig`` command."""

import sys

from learig.rig.cli import main

sys.exit(main())
