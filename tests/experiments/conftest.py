import pytest

from vservo import experiment
from vservo.session import execute


@pytest.fixture
def run_exp(tmp_path):
    """Run an experiment with ``--set`` items into a temporary directory; returns the Outcome."""

    def _run(name, sets, uncertified=False, video=False, sub="run"):
        exp = experiment.get(name)
        cfg = exp.resolve_config(None, sets)
        return execute(exp, cfg, tmp_path / sub, uncertified=uncertified, video=video, progress=False,
                       echo=lambda s: None)

    return _run
