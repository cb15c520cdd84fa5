"""Durable trajectory jobs: the SQLite store, the executor back-ends and the runner that joins them."""
