"""``python -m gaitsynth.studies.cli``: the ``gaitsynth`` command."""

import sys

from . import main

sys.exit(main())
