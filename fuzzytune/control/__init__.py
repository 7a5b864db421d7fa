"""Vergence controllers behind one protocol: fuzzy, ref. [5] hill climb, disparity, oracle."""
