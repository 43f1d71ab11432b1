"""``python -m jamicbot``: the same as the ``jamicbot`` command."""

from .cli import main

raise SystemExit(main())
