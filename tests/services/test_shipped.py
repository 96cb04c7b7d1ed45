"""Where the shipped data is: in a checkout, the repository's own schedules/ (so --update-baselines writes
there), and shipped schedules found by name wherever the command runs."""

from services import shipped
from tests.conftest import SCHEDULES


def test_a_checkout_reads_and_writes_the_repositorys_own_folders():
    assert SCHEDULES.resolve() == shipped.SCHEDULES_DIR
    assert (SCHEDULES / "baselines").resolve() == shipped.BASELINES_DIR
    assert shipped.schedule_names() == sorted(p.name for p in SCHEDULES.glob("*.yaml"))


def test_a_schedule_is_a_file_first_then_a_shipped_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert shipped.schedule_file("thin") == shipped.SCHEDULES_DIR / "thin.yaml"
    (tmp_path / "thin.yaml").write_text("name: mine\n")
    assert shipped.schedule_file("thin.yaml").resolve() == tmp_path / "thin.yaml"  # a file here wins
    assert str(shipped.schedule_file("elsewhere/thin.yaml")) == "elsewhere/thin.yaml"  # a path is never a name
    assert shipped.find_schedule("../schedules/thin.yaml") is None
