"""The bench: scenarios, runner, gait-diagram analysis, assertions, MCAP triage."""
