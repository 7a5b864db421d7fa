"""Closed-loop replay, metrics, method sweeps and tuning."""
