"""Log lines that stay bounded whatever a peer sends: its text cut short, and a rate limit per key.

    throttle = LogThrottle(burst=10, rate_hz=1.0)
    allowed, suppressed = throttle.allow(topic)
    if allowed:
        logger.error(short_text(f'{topic}: {reason}', 400) + (f' ({suppressed} more)' if suppressed else ''))
"""
import time

MAX_TEXT = 80   # characters of a peer's string quoted in a log line: a 1 MB string is never echoed


def short_text(value, limit=MAX_TEXT):
    """``value`` (``str`` of it) on one line, cut to ``limit`` characters with the length it had:
    'xxx... (1000000 characters)'."""
    text = str(value).replace('\r', ' ').replace('\n', ' ')
    if len(text) <= limit:
        return text
    tail = f'... ({len(text)} characters)'
    return text[:max(0, limit - len(tail))] + tail


class LogThrottle:
    """Per key: ``burst`` lines at once, then ``rate_hz`` lines a second; ``allow`` counts the rest.

    A token bucket kept as the time its next token is due (the generic cell
    rate algorithm), so a steady flood is allowed exactly every
    ``1 / rate_hz`` seconds, without rounding drift.
    """

    def __init__(self, burst=1, rate_hz=1.0, clock=time.monotonic):
        if burst < 1 or not rate_hz > 0:
            raise ValueError(f'burst must be >= 1 and rate_hz > 0, got {burst} and {rate_hz}')
        self.burst, self.rate_hz, self.clock = int(burst), float(rate_hz), clock
        self.due, self.suppressed = {}, {}

    def allow(self, key):
        """(True, lines suppressed since the last allowed one) or (False, None) when this one is suppressed."""
        now = self.clock()
        interval = 1.0 / self.rate_hz
        due = max(self.due.get(key, now), now)
        if due - now > (self.burst - 1) * interval:
            self.suppressed[key] = self.suppressed.get(key, 0) + 1
            return False, None
        self.due[key] = due + interval
        return True, self.suppressed.pop(key, 0)


class DropLog:
    """Dropped input messages as errors: one line per topic per ``interval_s``, then the count suppressed.

    A core step calls ``drop(topic, defect)`` for every message it refuses;
    under a flood the log gets one line a second per topic naming the topic,
    the defect (cut to :data:`MAX_TEXT`) and how many more were dropped
    since the last line. Logging is no output of the step, so its wall clock
    does not touch replay determinism. ``counts`` has every drop per topic.
    """

    def __init__(self, logger, name, interval_s=1.0, clock=time.monotonic):
        self.logger, self.name = logger, name
        self.throttle = LogThrottle(burst=1, rate_hz=1.0 / float(interval_s), clock=clock)
        self.counts = {}

    def __call__(self, topic, defect):
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self._line(topic, f'{self.name}: dropped a message on {topic}: {short_text(defect)}', 'dropped on it')

    def error(self, key, text):
        """``text`` as an error, at most one line per ``key`` per interval (a flood of refused requests)."""
        self._line(('error', key), text, 'like it')

    def _line(self, key, text, what):
        allowed, suppressed = self.throttle.allow(key)
        if allowed and self.logger is not None:
            self.logger.error(text + (f' ({suppressed} more {what} since the last line)' if suppressed else ''))


def log_at(logger, level, text):
    """``logger.<level>(text)`` for 'error', 'warning' or 'info' (None: nothing), from one call site per
    severity: rclpy's logger refuses a call site whose severity changes between calls."""
    if logger is None:
        return
    if level == 'error':
        logger.error(text)
    elif level == 'warning':
        logger.warning(text)
    else:
        logger.info(text)
