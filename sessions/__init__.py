"""Run files, recorder, reader, replay, sessions and protocol, export, reports."""
