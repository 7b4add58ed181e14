/* align_ref.h - similarity alignment of two point sets (Umeyama 1991 / Horn 1987):
 * s, R, t minimising sum |s R a_i + t - b_i|^2, for judging recovered camera poses
 * against known ones. */
#ifndef CLNERF_ALIGN_REF_H
#define CLNERF_ALIGN_REF_H

/* a, b: n x 3 (n >= 3, not collinear). R row-major 3x3. Returns the RMS residual. */
double ref_align_similarity(const double *a, const double *b, int n, double *s, double R[9], double t[3]);

#endif
