"""``python -m spheropoly`` = the ``spheropoly`` command."""

import sys

from .cli import main

sys.exit(main())
