"""Progress of long stages: a tqdm bar on a terminal, a few plain lines otherwise.

``Progress(total, desc)`` is silent for small jobs (``total < min_total``).  On a TTY it
draws a tqdm bar on stderr; when stderr is not a terminal (a batch log) it prints
``desc: k/total`` at every tenth, so logs stay short.
"""
from __future__ import annotations

import sys


class Progress:
    def __init__(self, total: int, desc: str, min_total: int = 20):
        self.total, self.desc, self.n = int(total), desc, 0
        self.bar = None
        self.quiet = self.total < min_total
        self.step = max(self.total // 10, 1)
        if not self.quiet and sys.stderr.isatty():
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=self.total, desc=desc, leave=False, file=sys.stderr)
            except ImportError:
                self.bar = None

    def update(self, k: int = 1) -> None:
        self.n += k
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.update(k)
        elif self.n % self.step == 0 or self.n == self.total:
            print(f"{self.desc}: {self.n}/{self.total}", file=sys.stderr, flush=True)

    def grow(self, k: int) -> None:
        """More work than announced (retries)."""
        self.total += int(k)
        if self.bar is not None:
            self.bar.total = self.total
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
