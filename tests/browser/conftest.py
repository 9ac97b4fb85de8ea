"""Shared by the browser tests: the figures they measure, printed after the run."""

REPORT = {}


def pytest_terminal_summary(terminalreporter):
    if REPORT:
        terminalreporter.section("dashboard measurements")
        for k, v in REPORT.items():
            terminalreporter.write_line(f"{k}: {v}")
