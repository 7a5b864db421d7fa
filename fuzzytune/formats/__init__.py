"""Readers and writers: rule files (TOML) and configuration."""
