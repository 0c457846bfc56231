"""The wall-clock limit on agent calls (``--agent-step-timeout``).

:class:`AgentClock` arms ``ITIMER_REAL`` around each agent call, so SIGALRM raises
:class:`AgentStepTimeout` inside a call that runs too long. An agent that ignores or
blocks SIGALRM is caught by a watchdog thread instead, which ends the command through
:data:`hard_timeout_handler`.
"""

from __future__ import annotations

import signal
import threading
import time
from typing import Callable, Optional

import mjnav.supervisor as supervisor

DEFAULT_AGENT_STEP_TIMEOUT_S = 60.0
"""Wall-clock seconds one agent call (a step, or ``reset_episode``) may take by default
(here, in a module without torch, for the parsers of ``mjnav bench`` and ``mjnav render``;
:mod:`mjnav.eval.rollout` re-exports it)."""
HARD_LIMIT_GRACE_S = 5.0
"""How long past its limit an agent call that escaped SIGALRM may run before the watchdog
ends the command (at least; half the limit when that is longer)."""


def _fail_now(message: str) -> None:
    supervisor.fail_now(message)


hard_timeout_handler: Callable[[str], None] = _fail_now
"""Called from the watchdog thread with the one-line message when an agent call runs
past its limit and its grace; it must end the process (bench workers report through
their parent instead, see :mod:`mjnav.eval.bench`)."""


class _Watchdog:
    """One daemon thread per :class:`AgentClock` that calls :data:`hard_timeout_handler`
    when an armed call passes its hard deadline (armed and disarmed around each call,
    a few microseconds each; the thread starts once per clock, not per call)."""

    def __init__(self, describe: Callable[[], str]):
        self._describe = describe
        self._cond = threading.Condition()
        self._deadline = self._limit = None
        self._closed = False
        threading.Thread(target=self._watch, name="mjnav-agent-watchdog", daemon=True).start()

    def arm(self, deadline: float, limit: float) -> None:
        with self._cond:
            self._deadline, self._limit = deadline, limit
            self._cond.notify()

    def disarm(self) -> None:
        with self._cond:
            self._deadline = None

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify()

    def _watch(self) -> None:
        with self._cond:
            while not self._closed:
                if self._deadline is None:
                    self._cond.wait()
                    continue
                remaining = self._deadline - time.monotonic()
                if remaining > 0:
                    self._cond.wait(remaining)
                    continue
                limit = self._limit
                break
            else:
                return
        hard_timeout_handler(f"{self._describe()} took longer than {limit:g} s on one call and did not stop at "
                             "the time limit's signal (it ignores or blocks SIGALRM, or hangs in native code); "
                             "stopped. Raise the limit with --agent-step-timeout SECONDS")


class AgentStepTimeout(BaseException):
    """Raised inside an agent call that ran past its limit. A BaseException, so an
    agent's own ``except Exception`` does not swallow it."""


class AgentClock:
    """Wall-clock limit on agent calls: ``with AgentClock(60) as clock: clock.call(policy, td)``.

    In the main thread of a process with ``signal.setitimer`` (Linux, macOS; every
    bench worker is such a process), ``ITIMER_REAL`` is armed around each call and
    SIGALRM raises :class:`AgentStepTimeout` inside it: a hung Python loop or sleep
    is interrupted (code stuck inside one C call is interrupted when the call
    returns). Elsewhere, a call that ran too long fails after it returns. On exit the
    previous SIGALRM handler is put back; a timer someone else had armed keeps running
    and still fires on time, calling its own handler. While it is active, a real
    Ctrl-C (SIGINT) is noted in ``interrupted``, so a KeyboardInterrupt that an agent
    raised itself can be told from one.
    """

    def __init__(self, limit: Optional[float]):
        self.limit = limit
        self._main = threading.current_thread() is threading.main_thread()
        self._timer = limit is not None and self._main and hasattr(signal, "setitimer")
        self.interrupted = False  # a real SIGINT arrived
        self.outer_fired = False  # the outer timer's handler ran (its exception is not the agent's)
        self._deadline = None  # of the call in progress
        self._outer = None  # (deadline, interval) of the ITIMER_REAL that was armed before
        self._prev_alarm = self._prev_int = None
        self._watchdog: Optional[_Watchdog] = None  # started by the first call with a limit
        self.describe: Callable[[], str] = lambda: "the agent"
        """Names the agent and where it is, for the watchdog's message (set by the caller)."""

    def __enter__(self) -> "AgentClock":
        if self._timer:
            self._prev_alarm = signal.signal(signal.SIGALRM, self._on_alarm)
            delay, interval = signal.setitimer(signal.ITIMER_REAL, 0)
            if delay > 0:
                self._outer = (time.monotonic() + delay, interval)
        if self._main and callable(signal.getsignal(signal.SIGINT)):
            self._prev_int = signal.signal(signal.SIGINT, self._on_sigint)
        return self

    def __exit__(self, *exc) -> bool:
        if self._watchdog is not None:
            self._watchdog.close()
            self._watchdog = None
        if self._timer:
            signal.setitimer(signal.ITIMER_REAL, 0)
            # None: a handler installed outside Python, which cannot be put back; SIG_DFL is closest.
            signal.signal(signal.SIGALRM, signal.SIG_DFL if self._prev_alarm is None else self._prev_alarm)
            if self._outer is not None:
                deadline, interval = self._outer
                signal.setitimer(signal.ITIMER_REAL, max(deadline - time.monotonic(), 1e-6), interval)
        if self._prev_int is not None:
            signal.signal(signal.SIGINT, self._prev_int)
        return False

    def call(self, fn: Callable, *args):
        """``fn(*args)``, raising AgentStepTimeout once it has run for ``limit`` seconds.

        If the call is still running ``HARD_LIMIT_GRACE_S`` past its limit (an agent
        that ignores or blocks SIGALRM, or one off the main thread), a watchdog thread
        ends the command with :data:`hard_timeout_handler`."""
        if self.limit is None:
            return fn(*args)
        start = time.monotonic()
        if self._timer:
            self._deadline = start + self.limit
            self._arm(start)
        if self._watchdog is None:
            self._watchdog = _Watchdog(lambda: self.describe())
        self._watchdog.arm(start + self.limit + max(HARD_LIMIT_GRACE_S, 0.5 * self.limit), self.limit)
        try:
            result = fn(*args)
        finally:
            self._watchdog.disarm()
            if self._timer:
                signal.setitimer(signal.ITIMER_REAL, 0)
                self._deadline = None
        if time.monotonic() - start > self.limit:  # not interrupted in time, or it swallowed the alarm
            raise AgentStepTimeout
        return result

    def _arm(self, now: float) -> None:
        due = [d for d in (self._deadline, self._outer and self._outer[0]) if d is not None]
        if due:
            signal.setitimer(signal.ITIMER_REAL, max(min(due) - now, 1e-6))

    def _on_alarm(self, signum, frame) -> None:
        now = time.monotonic()
        if self._outer is not None and now >= self._outer[0] - 1e-4:
            deadline, interval = self._outer
            self._outer = (deadline + interval, interval) if interval else None
            self.outer_fired = True
            handler = self._prev_alarm
            if callable(handler):
                handler(signum, frame)
            elif handler == signal.SIG_DFL:  # the default action: end the process, as without us
                signal.signal(signal.SIGALRM, signal.SIG_DFL)
                signal.raise_signal(signal.SIGALRM)
            self.outer_fired = False
        if self._deadline is not None:
            if now >= self._deadline - 1e-4:
                raise AgentStepTimeout
            self._arm(now)

    def _on_sigint(self, signum, frame) -> None:
        self.interrupted = True
        self._prev_int(signum, frame)
