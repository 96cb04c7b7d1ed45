"""How the suite's cases are cut into batches: one mill a batch, a scenario's seed never split, none too big."""

from millsim.schedule import schedule_hash
from services.regress.batch import MAX_BATCH_CASES, case_batches
from services.regress.suite import cases_of, load_suite
from tests.conftest import SCENARIOS


def test_the_shipped_suite_batches_by_mill_with_each_seed_whole():
    cases = [c for e in load_suite([SCENARIOS]) for c in cases_of(e, None)]
    batches = case_batches(cases)
    assert sorted(i for b in batches for i in b) == list(range(len(cases)))  # every case once
    seed_of = {}
    for g, batch in enumerate(batches):
        assert 1 <= len(batch) <= MAX_BATCH_CASES
        mills = {(schedule_hash(cases[i].schedule), cases[i].scenario.looper) for i in batch}
        assert len(mills) == 1
        if cases[batch[0]].scenario.coil_change_schedules():  # a coil change runs alone, under each controller set
            assert len(batch) == 1
            continue
        for i in batch:
            assert seed_of.setdefault((cases[i].scenario_name, cases[i].seed), g) == g
    # the controller sets of a seed share its batch: paper-fig5's seed 3 runs under all five controllers at once
    fig5 = [b for b in batches if any(cases[i].scenario_name == "paper-fig5" and cases[i].seed == 3 for i in b)]
    assert len({cases[i].controller_set.label for i in fig5[0] if cases[i].scenario_name == "paper-fig5"}) == 5
