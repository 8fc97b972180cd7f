"""``python -m tridentnet``: the same as the ``tridentnet`` command."""

from tridentnet.cli import main

raise SystemExit(main())
