"""Prefect flows: thin wiring of a2r calls into tasks, retries, concurrency and events (ingest, train)."""
