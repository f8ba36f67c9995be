"""The helicopter and the task as pure numbers: no display, devices or files in here."""
