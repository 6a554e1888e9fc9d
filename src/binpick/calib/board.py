"""The calibration board: a printed ChArUco plate (a chessboard with ArUco markers in its white squares).

Board frame (OpenCV's): the origin at the board's top-left outer corner as printed, x along the rows
of squares, y down the columns, z into the plate (away from a viewer who reads the print); mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from binpick.errors import InputError

__all__ = ["DICTIONARIES", "ChArUcoBoard"]

# the dictionaries binpick accepts, by the name OpenCV gives them (cv2.aruco.DICT_<name>)
DICTIONARIES = ("4X4_50", "4X4_100", "5X5_50", "5X5_100", "6X6_50", "6X6_250")


@dataclass(frozen=True)
class ChArUcoBoard:
    """A ChArUco board as printed.

    Attributes
    ----------
    squares_x, squares_y : int
        Squares along x and y.
    square_mm : float
        Side of a chessboard square, mm (measure the print: the scale of every pose follows it).
    marker_mm : float
        Side of an ArUco marker, mm.
    dictionary : str
        One of :data:`DICTIONARIES`.
    """

    squares_x: int = 9
    squares_y: int = 7
    square_mm: float = 40.0
    marker_mm: float = 30.0
    dictionary: str = "4X4_50"

    def __post_init__(self) -> None:
        if self.squares_x < 3 or self.squares_y < 3:
            msg = f"a ChArUco board needs at least 3x3 squares, got {self.squares_x}x{self.squares_y}"
            raise InputError(msg)
        if not 0 < self.marker_mm < self.square_mm:
            msg = f"marker_mm ({self.marker_mm}) must be positive and smaller than square_mm ({self.square_mm})"
            raise InputError(msg)
        if self.dictionary not in DICTIONARIES:
            msg = f"unknown ArUco dictionary {self.dictionary!r}; choose one of {', '.join(DICTIONARIES)}"
            raise InputError(msg)

    @property
    def size_mm(self) -> tuple[float, float]:
        """Width (x) and height (y) of the squares' area, mm."""
        return self.squares_x * self.square_mm, self.squares_y * self.square_mm

    @property
    def n_corners(self) -> int:
        return (self.squares_x - 1) * (self.squares_y - 1)

    def opencv(self):  # -> cv2.aruco.CharucoBoard
        """The board as OpenCV's ``cv2.aruco.CharucoBoard``."""
        import cv2

        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, f"DICT_{self.dictionary}"))
        return cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_mm, self.marker_mm, d)

    def corners(self) -> NDArray[np.float64]:
        """``(N, 3)`` chessboard inner corners in the board frame (mm), in OpenCV's id order."""
        return np.asarray(self.opencv().getChessboardCorners(), dtype=np.float64).reshape(-1, 3)

    def image(self, px_per_mm: float = 8.0) -> NDArray[np.uint8]:
        """The print as an 8-bit image, ``px_per_mm`` pixels per mm, no margin: pixel ``(col, row)``
        covers the board point ``((col + 0.5) / px_per_mm, (row + 0.5) / px_per_mm, 0)``."""
        w, h = self.size_mm
        size = (round(w * px_per_mm), round(h * px_per_mm))
        return np.asarray(self.opencv().generateImage(size, marginSize=0, borderBits=1), dtype=np.uint8)

    def to_dict(self) -> dict:
        return {
            "type": "charuco",
            "squares_x": self.squares_x,
            "squares_y": self.squares_y,
            "square_mm": self.square_mm,
            "marker_mm": self.marker_mm,
            "dictionary": self.dictionary,
        }

    @classmethod
    def from_dict(cls, d: dict) -> ChArUcoBoard:
        try:
            return cls(
                int(d["squares_x"]),
                int(d["squares_y"]),
                float(d["square_mm"]),
                float(d["marker_mm"]),
                str(d.get("dictionary", "4X4_50")),
            )
        except KeyError as e:
            msg = f"the board description lacks {e.args[0]!r}; it needs squares_x, squares_y, square_mm, marker_mm"
            raise InputError(msg) from None
