"""The ETA of a batch counts only the computed cases, by their costs (riders.experiments.eta)."""

from __future__ import annotations

import pytest

from riders.cli.reproduce import section_eta, section_record
from riders.experiments import Batch, Runner
from riders.experiments.eta import CostEta, format_seconds


class Clock:
    """A clock that moves only when told to."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_cold_batch_rate_from_the_first_finished_case():
    clock = Clock()
    eta = CostEta([6, 6, 1, 1, 1, 1], workers=2, clock=clock)
    assert eta.remaining() is None  # no prior, nothing finished: unknown, not a guess
    clock.t += 12.0
    eta.done(0)  # a cost-6 case took 12 s: 2 worker-s per unit of cost
    assert eta.rate == pytest.approx(2.0)
    # case 1 (cost 6) has run 12 s of its 12; case 2 starts now (2 s), cases 3-5 queued (2 s each)
    assert eta.remaining() == pytest.approx((0 + 2 + 3 * 2) / 2)
    clock.t += 1.0
    eta.done(1)  # took 13 s: rate (12 + 13) / 12
    rate = 25 / 12
    assert eta.rate == pytest.approx(rate)
    # case 2 ran 1 s, case 3 starts now, cases 4-5 queued
    assert eta.remaining() == pytest.approx(((rate - 1) + 3 * rate) / 2)


def test_the_tail_waits_for_the_longest_case_left():
    clock = Clock()
    eta = CostEta([10, 1], workers=4, clock=clock)  # two workers idle: no sharing the big case
    clock.t += 2.0
    eta.done(1)
    assert eta.remaining() == pytest.approx(2.0 * 10 - 2.0)
    clock.t += 18.0
    eta.done(0)
    assert eta.remaining() == 0.0


def test_prior_rate_before_the_first_case_and_cached_cases_do_not_count():
    clock = Clock()
    # a partly warm batch: 30 cases cached, the 3 computed (costs 6, 1, 1) are all the ETA sees
    eta = CostEta([6, 1, 1], workers=2, prior=1.5, clock=clock)
    assert eta.remaining() == pytest.approx(max(1.5 * 8 / 2, 1.5 * 6))
    clock.t += 3.0
    eta.done(1)  # a cost-1 case took 3 s: measured rate 3 replaces the prior
    assert eta.rate == pytest.approx(3.0)
    eta.done(1)  # a second report of the same case is ignored
    assert eta.rate == pytest.approx(3.0)
    with pytest.raises(ValueError, match="costs"):
        CostEta([-1], workers=1)


def test_format_seconds():
    assert [format_seconds(x) for x in (None, 0.4, 59.6, 200, 3900)] == ["?", "0 s", "1 min 00 s",
                                                                         "3 min 20 s", "1 h 05 min"]  # fmt: skip


FAKE = Clock()


def costly(x):
    FAKE.t += 2.0 * x  # a case of cost x takes 2x seconds of the (fake) clock
    return x


def test_run_cases_eta_counts_computed_cases_and_learns_their_rate(tmp_path):
    runner = Runner("local", workers=1, cache=tmp_path, progress=False)
    runner.clock = FAKE
    seen: list[Batch] = []
    runner.on_batch = seen.append
    items = [3, 1, 1, 1]
    inputs = [{"x": i, "k": k} for k, i in enumerate(items)]
    runner.run(costly, items[:2], inputs=inputs[:2], costs=items[:2], desc="b")  # fills 2 of 4
    assert seen[0].eta is None and seen[0].rate == pytest.approx(2.0)  # cold: measured
    assert runner.rates["b"] == pytest.approx(2.0)
    runner.run(costly, items, inputs=inputs, costs=items, desc="b")
    batch = seen[1]
    assert (batch.cached, batch.computed, batch.cost, batch.total_cost) == (2, 2, 2.0, 6.0)
    assert batch.eta == pytest.approx(2.0 * 2)  # the 2 computed cases at the learnt rate, one worker
    assert batch.seconds == pytest.approx(4.0)
    runner.run(costly, items, inputs=inputs, costs=items, desc="b")
    assert seen[2].computed == 0 and seen[2].eta == 0.0 and seen[2].seconds == 0.0


def test_section_eta_from_the_last_report():
    batches = [Batch("identification", 40, 0, 40, 50.0, 50.0, None, None, seconds=100.0, rate=4.0)]
    record = section_record(103.0, batches)
    assert record == {"seconds": 103.0, "overhead": 3.0, "costs": {"identification": 50.0}}
    text = section_eta(record, {"identification": 4.0}, workers=2)
    assert text == "ETA 3 s if its cases are cached, 1 min 43 s if they are computed"
    assert "unknown yet" in section_eta(record, {}, workers=2)
    assert "unknown (first report" in section_eta(None, {}, 2)
    assert "unknown (first report" in section_eta(12.5, {}, 2)  # the old timings file: seconds only
    assert section_eta({"overhead": 0.5, "costs": {}}, {}, 2) == (
        "ETA 0 s (its time in the last report with this cache)"
    )
