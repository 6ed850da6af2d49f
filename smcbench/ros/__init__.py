"""Recorded robot logs: import a ROS log as a dataset (``smcbench import``), export one as ROS 2.

:func:`import_log` reads a ROS 2 MCAP (or, with the ``ros`` extra, a ROS 1 bag or a ROS 2 bag
folder), resamples the fields an import map names onto one step clock and writes a standard
instance of the ``recorded`` world.
"""
from .importer import import_log
from .mapfile import ImportMap, MapError, parse_map, read_map

__all__ = ["import_log", "ImportMap", "MapError", "parse_map", "read_map"]
