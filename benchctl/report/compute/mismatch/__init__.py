"""The read/update mismatch in the report: per-run referred-to-sensor metrics (:mod:`.sensor`)
and the mismatch campaign's k′/k points and theory curves (:mod:`.campaign`)."""
