"""Vergence controllers behind one protocol: fuzzy, ref. [5] hill climb, disparity, oracle.

Import the controllers from their modules (``fuzzytune.control.fuzzy.FuzzyController`` ...);
the fuzzy one needs the engine, the others do not.
"""
