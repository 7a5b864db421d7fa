"""The rule-base data model, membership-function kinds and validation."""
