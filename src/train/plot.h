/* plot.h - the training curve RUN/curve.png: train loss (log scale) above train
 * PSNR (dB), against steps, with grid lines and tick labels drawn in a built-in
 * 5x7 bitmap font. Each pixel column shows the range of the steps it covers (a
 * light band) and their mean (a dark line), so 200k noisy steps stay readable. */
#ifndef CLNERF_PLOT_H
#define CLNERF_PLOT_H

#define PLOT_W 960
#define PLOT_H 720

/* Renders the plot: returns w*h*3 floats in [0,1] (malloc'd, row-major, top row
 * first). Non-finite values (and loss <= 0) are skipped; n may be 0. w >= 320, h >= 240. */
float *plot_render(const long *step, const double *loss, const double *psnr, int n, int w, int h);
/* Renders and writes a PNG atomically (img_write_png). 0, CN_EINPUT or CN_ERUNTIME. */
int plot_curves(const char *png, const long *step, const double *loss, const double *psnr, int n, int w, int h);
/* Text in the built-in 5x7 font (digits, A-Z, . - + ( ) / : and e k d; other
 * lowercase letters are drawn as capitals), one pixel per font dot, 6 pixels per
 * character, top-left corner at (x, y), clipped to the w*h RGB image px. */
void plot_text(float *px, int w, int h, int x, int y, const char *s, const float rgb[3]);
/* Width in pixels of plot_text's rendering of s. */
int plot_text_width(const char *s);
/* One panel of y against x (markers at the points, joined), with a title and an
 * x-axis label, at PLOT_W x PLOT_H/2 (the test PSNR against training time). */
int plot_series(const char *png, const long *x, const double *y, int n, const char *title, const char *xlabel);
/* Plots a training log (progress.h's CSV) into png at PLOT_W x PLOT_H. */
int plot_log(const char *csv, const char *png);

#endif
