"""The facade in three dimensions: its plane frame in site coordinates, the camera pose,
3D control used as 3D (resection), and the relief allowance that follows from the pose.

- :mod:`rectify.spatial.facade_plane` -- the facade frame (origin, X and Y axes) in E, N, H;
- :mod:`rectify.spatial.pose` -- the camera pose from K^-1 H, and the resection on 3D control;
- :mod:`rectify.spatial.control3d` -- the resection compared with the homography, and which one is used;
- :mod:`rectify.spatial.resection_fit` -- the resection as the photo's adjustment (residuals, sigma0,
  the wall homography's covariance, blunders, points located at a depth);
- :mod:`rectify.spatial.relief` -- relief displacement and allowance over the photo-plane.
"""
