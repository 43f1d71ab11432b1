"""Run-log analysis: reading logs, reports, plots, overlay video, release and coverage studies."""
