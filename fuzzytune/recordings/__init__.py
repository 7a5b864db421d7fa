"""Recorded encoder-and-image logs of the head: format, reader, writer, catalog."""
