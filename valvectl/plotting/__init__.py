"""Plotting: functions that draw on a given matplotlib Axes and return it (never show())."""
