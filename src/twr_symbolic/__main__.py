"""``python -m twr_symbolic`` is the ``twr-symbolic`` command."""

from .cli import main

raise SystemExit(main())
