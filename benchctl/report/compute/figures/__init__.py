"""Campaign figures' data: the waterfall and the comb spacing sweep (drawn by report/render)."""

from __future__ import annotations

from benchctl.report.model import CampaignReport


def campaign_figures(report: CampaignReport) -> CampaignReport:
    """Fill ``report.waterfall`` and ``report.comb_sweep`` from its analysed runs."""
    from benchctl.report.compute.figures.comb_sweep import comb_sweep
    from benchctl.report.compute.figures.waterfall import waterfall

    report.waterfall = waterfall(report.good_runs)
    report.comb_sweep = comb_sweep(report.good_runs)
    return report
