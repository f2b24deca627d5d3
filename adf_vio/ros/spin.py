"""An executor spun in a background thread that stops before anything is destroyed.

``executor.spin()`` in a thread and ``executor.shutdown()`` from another race in rclpy
(Jazzy): ``shutdown`` does not wait for the spinning thread (whatever its timeout), destroys
the executor's guard condition under it (the spin thread then dies with ``InvalidHandle``:
seen in 1 of 300 stress runs) and lets the caller destroy nodes whose handles that thread
still holds in a wait set. :class:`Spinner` spins in short ``spin_once`` steps and
:meth:`Spinner.stop` joins the thread first, so the executor, the nodes and the context are
torn down only once nobody waits on them.
"""

from __future__ import annotations

import threading
from typing import Any


class Spinner:
    """Spin ``executor`` in a daemon thread until :meth:`stop`.

    Args:
        executor: An rclpy executor with its nodes added.
        period_s: Longest wait of one ``spin_once`` [s]: how long :meth:`stop` may take.
        name: The thread's name (shown in stack dumps).
    """

    def __init__(self, executor: Any, period_s: float = 0.05, name: str = 'ros_spin') -> None:
        self.executor = executor
        self.period_s = period_s
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        from rclpy.executors import ExternalShutdownException

        while not self._stop.is_set():
            try:
                self.executor.spin_once(timeout_sec=self.period_s)
            except ExternalShutdownException:  # the context was shut down elsewhere
                return

    def stop(self, timeout_s: float = 5.0) -> bool:
        """Stop spinning, join the thread, then shut the executor down.

        Returns:
            Whether the thread ended within ``timeout_s`` (the executor is shut down only then:
            a thread still inside a wait set must not lose its handles).
        """
        self._stop.set()
        self.thread.join(timeout=timeout_s)
        if self.thread.is_alive():
            return False
        self.executor.shutdown(timeout_sec=timeout_s)
        return True
