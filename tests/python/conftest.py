"""Under the test command a skipped test is a failed one.

scripts/test.sh sets MAP_SCORER_NO_SKIPS=1: a suite that would skip (an environment variable
misspelt, a venv missing, a fixture that found nothing to check) then fails, saying why, instead
of turning green without having tested. Run by hand without it, skips stay skips.
"""

import os

import pytest

NO_SKIPS = os.environ.get("MAP_SCORER_NO_SKIPS") == "1"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if NO_SKIPS and report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        report.outcome = "failed"
        report.longrepr = f"skipped under the test command (MAP_SCORER_NO_SKIPS=1): {reason}"
