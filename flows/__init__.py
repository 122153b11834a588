"""Prefect flows that wire a2r calls into tasks, retries, concurrency and events; empty for now."""
