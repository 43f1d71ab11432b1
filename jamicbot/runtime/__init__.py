"""The real-time loop, its scheduling, the telemetry writer and the run summary."""
