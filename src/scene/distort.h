/* distort.h - lens distortion on the host, in double: the models of Camera.dist_model
 * (../shared/docs/nerf-reference.md §7), the same Newton iterations as kernels/rays.cl
 * (there in float), the forward models, and the load-time check that a camera's
 * inverse exists over its whole image.
 *
 * Coefficients as Camera.dist: OPENCV k1 k2 k3 k4 p1 p2 (k4 is COLMAP's unused slot,
 * applied as nerfstudio does: the radial factor 1 + k1 r2 + k2 r2^2 + k3 r2^3 + k4 r2^4);
 * FISHEYE k1 k2 k3 k4 (theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 +
 * k4 theta^8)). Coordinates are normalised: xd = (u + off - cx)/fx, yd = (v + off - cy)/fy
 * (image axes: y down). Directions are in the camera's OpenGL axes (x right, y up,
 * looking down -z): OPENCV and NONE give (x, -y, -1), FISHEYE a unit vector. */
#ifndef CLNERF_DISTORT_H
#define CLNERF_DISTORT_H

#include "scene.h"

/* The kernel's and this file's iteration budget and stopping rule: stop once
 * step^2 < DIST_STOP (float in the kernel), at most DIST_ITERS steps; a step is 0
 * where |Jacobian| <= DIST_DET_EPS (no division by ~0). */
#define DIST_ITERS 20
#define DIST_STOP 1e-10
#define DIST_DET_EPS 1e-6

/* OPENCV forward model: undistorted (x, y) -> distorted (xd, yd). */
void dist_opencv_forward(const float k[8], double x, double y, double *xd, double *yd);
/* Its inverse by Newton's method from (xd, yd) (nerfstudio
 * radial_and_tangential_undistort's analytic Jacobian). stop: step^2 threshold
 * (DIST_STOP for the kernel's rule; smaller for a tighter answer). Returns the
 * number of steps taken when converged, -1 when not (x, y hold the last iterate). */
int dist_opencv_undistort(const float k[8], double xd, double yd, double stop, double *x, double *y);
/* FISHEYE: theta_d of theta, and theta of theta_d (Newton from theta_d; as above). */
double dist_fisheye_forward(const float k[8], double theta);
int dist_fisheye_undistort(const float k[8], double theta_d, double stop, double *theta);

/* The camera-axes direction of normalised distorted coordinates (xd, yd) for the
 * model (CAM_DIST_*), as kernels/rays.cl computes it. Returns 0 when the inverse
 * converged (or model is NONE), -1 otherwise. */
int dist_direction(int model, const float k[8], double xd, double yd, double d[3]);
/* The inverse: normalised distorted coordinates of camera-axes direction d. Returns
 * 0, or -1 when d cannot be imaged (behind an OPENCV camera, on a fisheye's axis
 * opposite). */
int dist_project(int model, const float k[8], const double d[3], double *xd, double *yd);

/* The cosine of the widest angle between the optical axis and a ray of camera c
 * (sampled over the image border; c's pixels at +off), or -1 when the inverse does
 * not converge there. */
double dist_min_cos(const Camera *c, double off);

/* Load-time check of every distinct distorted camera of s (after --downscale): over
 * every border pixel and a grid inside, the inverse converges within DIST_ITERS
 * steps in double, the forward model's Jacobian is positive there, and the distorted
 * radius grows with the radius out to the widest point of the image. Returns 0 or
 * CN_EINPUT "FILE: k1..: the lens distortion cannot be inverted over the image
 * (pixel X,Y): ..." (FILE: the pose file, else the camera's image). */
int dist_check_scene(const Scene *s);

/* "OPENCV k1 0.0578 k2 -0.0805 k3 0 k4 0 p1 -0.00098 p2 0.00016" (or "OPENCV_FISHEYE
 * k1 .. k4 ..", "none") into buf, each coefficient as dist_short. */
const char *dist_describe(int model, const float k[8], char *buf, size_t n);
/* v as the shortest decimal that reads back as the same float (0.0578f -> 0.0578). */
double dist_short(float v);
/* The transforms.json / COLMAP name of a model: "PINHOLE", "OPENCV", "OPENCV_FISHEYE". */
const char *dist_model_name(int model);

#endif
