"""The report: summary.json, report.md and the figures, assembled from the measures and the studies."""
