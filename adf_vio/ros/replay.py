"""The ``bag_replay`` executable: publish a bag's raw messages with their recorded stamps."""

from __future__ import annotations

import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Not built yet: see the node issue (6)."""
    print('bag_replay is not built yet (issue 6)', file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
