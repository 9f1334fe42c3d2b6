"""The job queue: submission, atomic claims with leases, heartbeats, rescue, completion."""
