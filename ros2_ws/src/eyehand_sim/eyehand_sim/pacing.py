"""sim_node's pacing, without ROS: physics steps owed at a wall time (:class:`RealTimePacer`) and
publications on a fixed sim-time grid (:class:`RateSchedule`)."""
import math

MAX_BACKLOG_S = 0.25         # wall s of due steps kept; an older backlog is dropped, not burst through


def _next_due(due, now, period):
    """The next multiple of ``period`` after ``now`` on the grid through ``due`` (no bursts after a stall).

    ``now`` may be a hair before ``due`` (is_due's 1e-9 s tolerance): without the max the grid point was
    ``due`` itself, published again at the next step; where the steps' and the grid's rounding errors have
    that sign (sim time 175 to 290 s at 240 steps/s) the default 50 Hz /joint_states came at 60 Hz."""
    return due + period * (max(0, math.floor((now - due) / period + 1e-9)) + 1)


def _period(rate_hz):
    return 1.0 / rate_hz if rate_hz > 0 else math.inf


class RateSchedule:
    """Publication times every 1 / rate_hz s of sim time on a fixed grid; the rate may change between calls.

    ``rate_hz`` 0 never publishes. A new rate applies from the last
    publication on (or from ``now`` if there was none), so a slower rate
    does not wait for the old grid and 0 -> 2 Hz starts at once.
    """

    def __init__(self, rate_hz, first_due):
        self.rate_hz = rate_hz
        self.due = first_due
        self.last = None

    def is_due(self, now, rate_hz):
        """True (and the next time scheduled) when a publication is due at sim time ``now``."""
        if rate_hz != self.rate_hz:
            self.rate_hz = rate_hz
            self.due = (self.last if self.last is not None else now) + _period(rate_hz)
        if now + 1e-9 < self.due:
            return False
        self.last = now
        self.due = _next_due(self.due, now, _period(self.rate_hz))
        return True


class RealTimePacer:
    """Physics steps due at a wall time, at ``steps_per_s`` steps per wall second.

    ``due(now_s)`` says how many steps are owed since the start; steps owed
    beyond ``max_backlog_s`` of wall time are forgiven (``dropped`` counts
    them) so that a long stall slows sim time down instead of being burst
    through afterwards.
    """

    def __init__(self, steps_per_s, now_s, max_backlog_s=MAX_BACKLOG_S):
        self.steps_per_s = float(steps_per_s)
        self.origin_s = float(now_s)
        self.max_backlog = max(1, int(math.ceil(self.steps_per_s * max_backlog_s)))
        self.steps = 0            # steps done since origin_s
        self.dropped = 0

    def due(self, now_s):
        owed = int((now_s - self.origin_s) * self.steps_per_s + 1e-6) - self.steps
        if owed > self.max_backlog:
            self.dropped += owed - self.max_backlog
            self.origin_s += (owed - self.max_backlog) / self.steps_per_s
            owed = self.max_backlog
        return max(owed, 0)

    def done(self, n=1):
        self.steps += n
