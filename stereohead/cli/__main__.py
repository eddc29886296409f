"""``python -m stereohead.cli``: the same as the ``stereohead`` command."""

import sys

from stereohead.cli import main

sys.exit(main())
