"""Limits of a batch file, its input and output columns, and :class:`BatchFileError`."""

from __future__ import annotations

#: Largest number of data rows of one file.
MAX_ROWS = 100_000
#: Largest file [bytes] (20 MB).
MAX_BYTES = 20 * 1024 * 1024
#: Most columns of a file (the inputs are 13; the rest are carried through).
MAX_COLUMNS = 256
#: Most cells of a file (100,000 rows of 20 columns).
MAX_CELLS = 2_000_000
#: Longest cell [characters]: Excel's own limit.
MAX_CELL_CHARS = 32_767
#: Largest number of rows stored as analyses in one run (each is a database record).
MAX_STORE_ROWS = 10_000

#: Required radiograph parameters [mm, deg].
REQUIRED = ("l_mm", "c_mm", "h_mm", "z_mm", "x_mm", "r_mm", "ce_deg")
#: Optional body mass [kg] and necrotic cap [deg].
OPTIONAL = ("weight_kg", "necrosis_theta_deg", "necrosis_phi_deg", "necrosis_size_deg")
_NECROSIS = OPTIONAL[1:]
#: Text columns; ``side`` (left/right, optional) is the analysed hip of the row, echoed
#: with the input columns.
_TEXT = ("identifier", "group", "side")
_KNOWN = (*_TEXT, *REQUIRED, *OPTIONAL)
#: Result columns of the output, in order (keys of the JSON contract; ``pmax_mpa`` empty
#: without a body mass).
RESULT_COLUMNS = ("R_bw", "theta_R_deg", "pole_theta_deg", "pmax_bw", "gradient_index_bw",
                  "functional_angle_deg", "pmax_mpa")
#: Leading columns of the output.
HEAD_COLUMNS = ("row", "identifier", "group", "status", "error", "error_field")
#: Columns after the results: the overall reading, which head it describes, and a note
#: (why a necrotic head could not be evaluated, or why a row was not stored).
READING_COLUMNS = ("reading", "basis", "note")


class BatchFileError(Exception):
    """The file cannot be read as a table of hips (message safe to show)."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message
