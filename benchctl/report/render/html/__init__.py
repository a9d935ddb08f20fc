"""report.html: page (the self-contained page) and filters (the filter sections)."""
