"""Bounded log lines: a peer's text cut short, a rate limit per key, dropped messages counted."""
import pytest

from eyehand_common.log import DropLog, LogThrottle, log_at, short_text


class Log:
    def __init__(self):
        self.lines = []

    def error(self, text):
        self.lines.append(('error', text))

    def warning(self, text):
        self.lines.append(('warning', text))

    def info(self, text):
        self.lines.append(('info', text))


def test_short_text_is_one_line_of_at_most_the_limit_with_the_length_it_had():
    assert short_text('abc') == 'abc' and short_text(ValueError('bad\nvalue')) == 'bad value'
    cut = short_text('x' * 1_000_000, 40)
    assert len(cut) == 40 and cut.endswith('... (1000000 characters)') and cut.startswith('x' * 16)
    assert short_text('x' * 80) == 'x' * 80 and len(short_text('x' * 81)) == 80


def test_log_throttle_allows_a_burst_then_a_rate_and_counts_the_rest():
    now = [0.0]
    throttle = LogThrottle(burst=3, rate_hz=1.0, clock=lambda: now[0])
    assert [throttle.allow('t')[0] for _ in range(5)] == [True, True, True, False, False]
    assert throttle.allow('other') == (True, 0)
    now[0] = 1.0
    assert throttle.allow('t') == (True, 2)
    assert throttle.allow('t') == (False, None)
    now[0] = 10.0       # quiet for long: a whole burst again, never more
    assert [throttle.allow('t')[0] for _ in range(4)] == [True, True, True, False]
    with pytest.raises(ValueError, match='rate_hz > 0'):
        LogThrottle(rate_hz=0.0)


def test_a_steady_flood_is_allowed_exactly_at_the_rate():
    now = [0.0]
    throttle = LogThrottle(burst=1, rate_hz=1.0, clock=lambda: now[0])
    allowed = []
    for k in range(1000):
        now[0] = k * 0.002
        if throttle.allow('t')[0]:
            allowed.append(k)
    assert allowed == [0, 500]


def test_drop_log_is_one_line_per_topic_per_second_with_the_suppressed_count():
    now = [0.0]
    log = Log()
    drop = DropLog(log, 'n', clock=lambda: now[0])
    for k in range(1000):
        now[0] = k * 0.002          # 500 a second for 2 s
        drop('/a', 'x' * 10_000)
    drop('/b', 'other')
    drop.error('refused goal', 'goal failed')
    assert drop.counts == {'/a': 1000, '/b': 1}
    errors = [text for level, text in log.lines if level == 'error']
    assert len(errors) == 2 + 1 + 1, errors   # /a at 0 and 1.0 s; /b once; the error once
    assert all(len(e) < 200 for e in errors)
    assert 'n: dropped a message on /a: xxx' in errors[0] and '(10000 characters)' in errors[0]
    assert 'more dropped on it' in errors[1] and '499 more' in errors[1], errors[1]
    assert errors[-1] == 'goal failed'


def test_log_at_keeps_one_call_site_per_severity():
    log = Log()
    for level in ('error', 'warning', 'info'):
        log_at(log, level, level)
    log_at(None, 'error', 'nowhere')
    assert log.lines == [('error', 'error'), ('warning', 'warning'), ('info', 'info')]
