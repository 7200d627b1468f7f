"""Files: motion tables and marker files (:mod:`.motion_files`, :mod:`.angle_tables`), results folders
(:mod:`.results_folder`)."""

from shoulder.io.angle_tables import read_angles_csv, write_angles_csv
from shoulder.io.motion_files import *  # noqa: F403  (the names in its __all__)
from shoulder.io.motion_files import __all__ as _motion_files
from shoulder.io.results_folder import write_results

__all__ = [*_motion_files, "read_angles_csv", "write_angles_csv", "write_results"]
