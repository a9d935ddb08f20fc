"""benchctl.report.compute — COMPUTING the report: run files -> RunReport / CampaignReport data.

batch (discover and analyse run files, in worker processes: pool), decode (re-decode and check
the raw bytes), analyse (decoded samples -> RunReport), outcome (analysis results -> named
metrics), curves (every plotted curve as data, the curves file), campaign_info (limits, expect and
analysis settings of a results directory), options (``--set``/``--filter`` and run selection),
limits and expect (pass/fail judgements), mechanism (torn reads or interference), filters_campaign
(the filter before/after table across runs), figures/ (the data of the waterfall and of the comb
spacing sweep), mismatch/ (the mismatch figure's data). Nothing here renders.
"""
