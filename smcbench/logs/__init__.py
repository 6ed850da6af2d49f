"""MCAP reading and writing of smcbench logs (columnar protobuf batches)."""
from .reader import LogError, LogReader
from .writer import PERIOD_NS, PROFILE, file_sha256, table_hash, write_log

__all__ = ["LogError", "LogReader", "PERIOD_NS", "PROFILE", "file_sha256", "table_hash", "write_log"]
