"""Recorder, bag recovery, analysis CLI, scenario runner and shared node support for bbh."""
