"""Campaign reports: PNG figures and an index.html regenerated from a campaign store and its traces.

matplotlib, scipy and scikit-learn are imported inside the functions that use them.
"""

from learner.report.writer import write_report

__all__ = ["write_report"]
