"""pantry.evaluate: zero-shot accuracy across object counts."""
