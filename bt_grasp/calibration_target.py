"""Calibration boards: what they look like, and their pose in a camera image (OpenCV).

A board is a chessboard or a ChArUco board of ``columns`` x ``rows`` squares of
``square`` metres.  Its frame (the *target* frame of :mod:`bt_grasp.calibration`)
is OpenCV's: the origin at the top-left corner of the printed pattern (the
corner of its first square, margin excluded), x along the columns, y along the
rows, z into the board, so that a camera in front of the board sees x right, y
down and z away from it when the board is upright in its image.

:func:`detect_board` finds the board's inner corners in a colour image
(``findChessboardCornersSB`` for a chessboard, ``aruco.CharucoDetector`` for a
ChArUco board) and solves the board's pose in the camera's optical frame with
``solvePnP`` (IPPE for a plane, refined by Levenberg-Marquardt) and the
image's intrinsics (no lens distortion: the RealSense colour stream is
rectified).  A chessboard must have an odd number of squares one way and an even
number the other, so that its orientation is unique: the detector orders the
corners from the board's black corner square.  :func:`board_image` draws the
board (OpenCV's ChArUco generator; a plain chessboard) for printing or for the
simulated cell.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bt_grasp.geometry import pose

#: The kinds of board.
BOARD_KINDS = ("chessboard", "charuco")
#: The ArUco dictionaries a ChArUco board may use (OpenCV's predefined ones).
DICTIONARIES = tuple(f"DICT_{bits}X{bits}_{n}" for bits in (4, 5, 6, 7) for n in (50, 100, 250, 1000)) + ("DICT_ARUCO_ORIGINAL",)
#: Fewest ChArUco corners for a pose.
MIN_CHARUCO_CORNERS = 6
#: Most RMS reprojection error, pixels, of the corners of a board found.
MAX_REPROJECTION_PX = 1.5


class BoardNotFound(Exception):
    """The board is not (wholly enough) in an image; the message says what was seen."""


@dataclass(frozen=True)
class BoardSpec:
    """A calibration board.

    Attributes:
        kind: ``chessboard`` or ``charuco``.
        columns, rows: squares along the board's x and y (a chessboard: one odd, one even).
        square: side of a square, metres.
        marker: side of an ArUco marker, metres (ChArUco only; smaller than ``square``).
        dictionary: the ArUco dictionary of the markers (ChArUco only), OpenCV's name, e.g. ``DICT_4X4_50``.
    """

    kind: str
    columns: int
    rows: int
    square: float
    marker: float | None = None
    dictionary: str = "DICT_4X4_50"

    def __post_init__(self) -> None:
        problems = []
        if self.kind not in BOARD_KINDS:
            problems.append(f"kind must be one of {', '.join(BOARD_KINDS)}, got {self.kind!r}")
        if not (isinstance(self.columns, int) and isinstance(self.rows, int) and min(self.columns, self.rows) >= 3):
            problems.append(f"a board needs at least 3 x 3 squares, got {self.columns} x {self.rows}")
        elif self.kind == "chessboard" and (self.columns + self.rows) % 2 == 0:
            problems.append(f"a chessboard needs an odd number of squares one way and an even number the other (its orientation is "
                            f"ambiguous otherwise), got {self.columns} x {self.rows}")
        if not (np.isfinite(self.square) and 0.001 <= self.square <= 0.5):
            problems.append(f"the square size must be from 0.001 to 0.5 m, got {self.square!r}")
        if self.kind == "charuco":
            if self.marker is None or not (np.isfinite(self.marker) and 0.0 < self.marker < self.square):
                problems.append(f"a ChArUco board needs a marker size above 0 and below the square size ({self.square!r} m), got {self.marker!r}")
            if self.dictionary not in DICTIONARIES:
                problems.append(f"unknown ArUco dictionary {self.dictionary!r} (known: {', '.join(DICTIONARIES)})")
            elif self.markers > _dictionary_size(self.dictionary):
                problems.append(f"a {self.columns} x {self.rows} ChArUco board has {self.markers} markers, more than "
                                f"{self.dictionary} holds ({_dictionary_size(self.dictionary)})")
        elif self.marker is not None:
            problems.append("a chessboard has no markers: leave the marker size out")
        if problems:
            raise ValueError("; ".join(problems))

    @property
    def markers(self) -> int:
        """How many ArUco markers a ChArUco board of this size has (on its white squares)."""
        return self.columns * self.rows // 2

    @property
    def inner_corners(self) -> tuple[int, int]:
        """(columns - 1, rows - 1): the grid of corners where four squares meet."""
        return self.columns - 1, self.rows - 1

    @property
    def size(self) -> tuple[float, float]:
        """The pattern's width (x) and height (y), metres, margin excluded."""
        return self.columns * self.square, self.rows * self.square

    def corner_points(self) -> np.ndarray:
        """(N, 3) the inner corners in the board frame, metres, row by row (x fastest): ((i + 1) s, (j + 1) s, 0)."""
        cols, rows = self.inner_corners
        j, i = np.mgrid[1:rows + 1, 1:cols + 1]
        return np.column_stack([i.ravel(), j.ravel(), np.zeros(i.size)]) * self.square

    def describe(self) -> str:
        """One line for people: ``chessboard 9 x 6 squares of 30 mm``."""
        text = f"{self.kind} {self.columns} x {self.rows} squares of {self.square * 1000:g} mm"
        return text + (f", markers of {self.marker * 1000:g} mm from {self.dictionary}" if self.kind == "charuco" and self.marker else "")

    def to_json(self) -> dict[str, Any]:
        """The spec as JSON-able values (the ``board`` of a recording)."""
        out: dict[str, Any] = {"kind": self.kind, "columns": self.columns, "rows": self.rows, "square": self.square}
        if self.kind == "charuco":
            out |= {"marker": self.marker, "dictionary": self.dictionary}
        return out

    @classmethod
    def from_json(cls, data: Any) -> BoardSpec:
        """The spec of :meth:`to_json`.

        Raises:
            ValueError: not a board's description.
        """
        if not isinstance(data, dict) or not {"kind", "columns", "rows", "square"} <= set(data) or set(data) - {
                "kind", "columns", "rows", "square", "marker", "dictionary"}:
            raise ValueError(f"a board is an object with kind, columns, rows, square (and marker, dictionary for ChArUco), got {data!r}")
        return cls(**data)


@dataclass(frozen=True)
class BoardDetection:
    """A board found in an image.

    Attributes:
        T_cam_target: (4, 4) the board frame in the camera's optical frame (metres).
        image_points: (N, 2) the corners found, pixels (x right, y down).
        object_points: (N, 3) the same corners in the board frame, metres.
        reprojection_px: RMS distance of the corners from where the pose puts them, pixels.
    """

    T_cam_target: np.ndarray
    image_points: np.ndarray
    object_points: np.ndarray
    reprojection_px: float

    @property
    def corners(self) -> int:
        """How many corners the pose rests on."""
        return len(self.image_points)

    @property
    def distance(self) -> float:
        """How far the board's origin is from the camera, metres."""
        return float(np.linalg.norm(self.T_cam_target[:3, 3]))

    def describe(self) -> str:
        """One line for people: corners, reprojection error, distance and tilt."""
        tilt = np.degrees(np.arccos(np.clip(self.T_cam_target[2, 2], -1.0, 1.0)))
        return (f"{self.corners} corners, reprojection {self.reprojection_px:.2f} px, {self.distance:.2f} m away, "
                f"tilted {tilt:.0f} deg")


def _dictionary(name: str) -> Any:
    import cv2

    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def _dictionary_size(name: str) -> int:
    return 1024 if name == "DICT_ARUCO_ORIGINAL" else int(name.rsplit("_", 1)[1])


def _charuco_board(board: BoardSpec) -> Any:
    import cv2

    assert board.marker is not None
    return cv2.aruco.CharucoBoard((board.columns, board.rows), board.square, board.marker, _dictionary(board.dictionary))


def board_image(board: BoardSpec, pixels_per_square: int = 100, margin_squares: float = 0.5) -> np.ndarray:
    """(H, W) uint8 picture of the board (black 0, white 255) with a white margin of ``margin_squares`` squares all round.

    The pattern's top-left corner (the board frame's origin) is at pixel
    ``round(margin_squares * pixels_per_square)`` from the top and from the left.
    """
    import cv2

    if pixels_per_square < 8:
        raise ValueError(f"a board picture needs at least 8 pixels a square, got {pixels_per_square}")
    margin = int(round(margin_squares * pixels_per_square))
    size = (board.columns * pixels_per_square, board.rows * pixels_per_square)
    if board.kind == "charuco":
        charuco = _charuco_board(board)
        for times in (1, 2, 3):  # OpenCV 5.1 refuses some sizes (a 9 x 6 board at 48, 98, 148 ... pixels a square): draw finer, then shrink
            try:
                pattern = charuco.generateImage((size[0] * times, size[1] * times), marginSize=0, borderBits=1)
                break
            except cv2.error:
                continue
        else:
            raise ValueError(f"OpenCV cannot draw the {board.describe()} at {pixels_per_square} pixels a square")
        if pattern.shape[::-1] != size:
            pattern = cv2.resize(pattern, size, interpolation=cv2.INTER_AREA)
    else:
        j, i = np.indices((board.rows, board.columns))
        squares = np.where((i + j) % 2 == 0, 0, 255).astype(np.uint8)  # the top-left square black
        pattern = np.kron(squares, np.ones((pixels_per_square, pixels_per_square), dtype=np.uint8))
    return cv2.copyMakeBorder(pattern, margin, margin, margin, margin, cv2.BORDER_CONSTANT, value=255)


def _grey(rgb: np.ndarray) -> np.ndarray:
    import cv2

    image = np.asarray(rgb)
    if image.ndim == 2:
        return image.astype(np.uint8)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"a board is found in an (H, W, 3) colour or (H, W) grey image, got shape {image.shape}")
    return cv2.cvtColor(image.astype(np.uint8), cv2.COLOR_RGB2GRAY)


def _chessboard_corners(grey: np.ndarray, board: BoardSpec) -> tuple[np.ndarray, np.ndarray]:
    """The inner corners of a chessboard in the order of :meth:`BoardSpec.corner_points`, and those points."""
    import cv2

    cols, rows = board.inner_corners
    found, corners = cv2.findChessboardCornersSB(grey, (cols, rows), flags=cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_ACCURACY)
    if not found:
        raise BoardNotFound(f"no {cols} x {rows} grid of chessboard corners (the whole board must be in view, with its white margin)")
    grid = corners.reshape(rows, cols, 2).astype(np.float64)
    # OpenCV may start the grid at any of the board's corners: first the handedness (x right, y down seen from the front) ...
    x, y = grid[0, 1] - grid[0, 0], grid[1, 0] - grid[0, 0]
    if x[0] * y[1] - x[1] * y[0] < 0:
        grid = grid[:, ::-1]
    # ... then the corner: the squares between inner corners (i, j) and (i + 1, j + 1) are black where i + j is even
    centres = (grid[:-1, :-1] + grid[1:, 1:] + grid[:-1, 1:] + grid[1:, :-1]) / 4
    shade = cv2.remap(grey.astype(np.float32), centres[..., 0].astype(np.float32), centres[..., 1].astype(np.float32), cv2.INTER_LINEAR)
    parity = np.indices(shade.shape).sum(axis=0) % 2 == 0
    if shade[parity].mean() > shade[~parity].mean():
        grid = grid[::-1, ::-1]
    return grid.reshape(-1, 2), board.corner_points()


def _charuco_corners(grey: np.ndarray, board: BoardSpec) -> tuple[np.ndarray, np.ndarray]:
    """The ChArUco corners found (by the ids of their markers), and their board-frame points."""
    import cv2

    charuco = _charuco_board(board)
    corners, ids, _, marker_ids = cv2.aruco.CharucoDetector(charuco).detectBoard(grey)
    markers = 0 if marker_ids is None else len(marker_ids)
    if ids is None or len(ids) < MIN_CHARUCO_CORNERS:
        raise BoardNotFound(f"{0 if ids is None else len(ids)} ChArUco corners ({markers} of {board.markers} markers of {board.dictionary}); "
                            f"at least {MIN_CHARUCO_CORNERS} are needed")
    if charuco.checkCharucoCornersCollinear(ids):
        raise BoardNotFound(f"the {len(ids)} ChArUco corners found lie on one line: show more of the board")
    object_points = np.asarray(charuco.getChessboardCorners(), dtype=np.float64)[ids.ravel()]
    return corners.reshape(-1, 2).astype(np.float64), object_points


def detect_board(rgb: np.ndarray, K: np.ndarray, board: BoardSpec, max_reprojection_px: float = MAX_REPROJECTION_PX) -> BoardDetection:
    """The board's pose in an image.

    Args:
        rgb: (H, W, 3) uint8 colour image (or (H, W) grey).
        K: (3, 3) the image's camera matrix, pixels.
        board: the board to look for.
        max_reprojection_px: corners further (RMS) than this from where the pose puts them are not the board (a grid
            guessed across something that hides part of it).

    Raises:
        BoardNotFound: the board (enough of it) is not in the image.
        ValueError: an image that is not one.
    """
    import cv2

    grey = _grey(rgb)
    image_points, object_points = (_chessboard_corners if board.kind == "chessboard" else _charuco_corners)(grey, board)
    K = np.asarray(K, dtype=np.float64)
    none = np.zeros(5)
    ok, rvec, tvec = cv2.solvePnP(object_points, image_points, K, none, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise BoardNotFound(f"solvePnP found no pose for the {len(image_points)} corners")
    rvec, tvec = cv2.solvePnPRefineLM(object_points, image_points, K, none, rvec, tvec)
    projected = cv2.projectPoints(object_points, rvec, tvec, K, none)[0].reshape(-1, 2)
    rms = float(np.sqrt(np.mean(np.sum((projected - image_points) ** 2, axis=1))))
    if rms > max_reprojection_px:
        raise BoardNotFound(f"the {len(image_points)} corners found are {rms:.1f} px (RMS) off any pose of a flat board (at most "
                            f"{max_reprojection_px:g}): is part of the board hidden?")
    T = pose(cv2.Rodrigues(rvec)[0], tvec.ravel())
    if T[2, 3] <= 0 or T[2, 2] <= 0:
        raise BoardNotFound("the board's pose puts it behind the camera or facing away from it")
    return BoardDetection(T, image_points, object_points, rms)
