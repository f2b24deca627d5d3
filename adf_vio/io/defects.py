"""Counting and reporting partial defects in a dataset (skipped rows, images, messages)."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

_log = logging.getLogger(__name__)

#: Number of example messages kept (and logged as warnings) per defect kind.
MAX_EXAMPLES = 3


@dataclass
class DefectReport:
    """Defects found while reading a dataset: counts per kind with a few example messages.

    Every defect is logged as a warning (the first :data:`MAX_EXAMPLES` of each kind in full,
    the rest only counted) and summarised by :meth:`summary` at the end of a stream.

    Attributes:
        source: The dataset path or name the defects belong to.
        counts: Number of defects per kind (e.g. ``'missing_image'``).
        examples: Up to :data:`MAX_EXAMPLES` messages per kind.
    """

    source: str = ''
    counts: dict[str, int] = field(default_factory=dict)
    examples: dict[str, list[str]] = field(default_factory=dict)

    def add(self, kind: str, message: str) -> None:
        """Count one defect of ``kind`` and log it (the first few of each kind).

        Args:
            kind: Short snake_case name of the defect (e.g. ``'unpaired_frame'``).
            message: One line naming the file or topic and the problem (logged as is).
        """
        n = self.counts.get(kind, 0) + 1
        self.counts[kind] = n
        if n <= MAX_EXAMPLES:
            self.examples.setdefault(kind, []).append(message)
            _log.warning('%s', message)
        elif n == MAX_EXAMPLES + 1:
            _log.warning('%s: more %s defects; counting them quietly', self.source, kind)

    @property
    def total(self) -> int:
        """Total number of defects of all kinds."""
        return sum(self.counts.values())

    def __bool__(self) -> bool:
        return self.total > 0

    def summary(self) -> str:
        """One line: the total and the count per kind, e.g. ``'2 defects: missing_image=2'``."""
        if not self.counts:
            return 'no defects'
        kinds = ', '.join(f'{k}={v}' for k, v in sorted(self.counts.items()))
        return f'{self.total} defects: {kinds}'

    def log_summary(self) -> None:
        """Log :meth:`summary` (a warning when there were defects, info otherwise)."""
        if self.counts:
            _log.warning('%s: %s', self.source, self.summary())
        else:
            _log.info('%s: no defects', self.source)
