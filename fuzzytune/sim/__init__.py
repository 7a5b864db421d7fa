"""The virtual binocular head: image rendering, sensor and servo models."""
