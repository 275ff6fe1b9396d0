"""Camera calibration from photos of a chessboard or a ChArUco board."""
