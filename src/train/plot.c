/* plot.c - see plot.h: a small raster plotter (lines, text in a 5x7 font, ticks). */
#include "plot.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../img/image.h"
#include "../util/util.h"
#include "progress.h"

#define S 2 /* text scale: 5x7 glyphs drawn as 10x14 */

// ---------------------------------------------------------------------------
// the font: 5x7 glyphs, '#' = ink

typedef struct { char c; const char *r[7]; } Glyph;

static const Glyph font[] = {
    {'0', {" ### ", "#   #", "#  ##", "# # #", "##  #", "#   #", " ### "}},
    {'1', {"  #  ", " ##  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "}},
    {'2', {" ### ", "#   #", "    #", "   # ", "  #  ", " #   ", "#####"}},
    {'3', {"#####", "   # ", "  #  ", "   # ", "    #", "#   #", " ### "}},
    {'4', {"   # ", "  ## ", " # # ", "#  # ", "#####", "   # ", "   # "}},
    {'5', {"#####", "#    ", "#### ", "    #", "    #", "#   #", " ### "}},
    {'6', {"  ## ", " #   ", "#    ", "#### ", "#   #", "#   #", " ### "}},
    {'7', {"#####", "    #", "   # ", "  #  ", " #   ", " #   ", " #   "}},
    {'8', {" ### ", "#   #", "#   #", " ### ", "#   #", "#   #", " ### "}},
    {'9', {" ### ", "#   #", "#   #", " ####", "    #", "   # ", " ##  "}},
    {'.', {"     ", "     ", "     ", "     ", "     ", " ##  ", " ##  "}},
    {'-', {"     ", "     ", "     ", " ### ", "     ", "     ", "     "}},
    {'+', {"     ", "  #  ", "  #  ", "#####", "  #  ", "  #  ", "     "}},
    {'(', {"   # ", "  #  ", " #   ", " #   ", " #   ", "  #  ", "   # "}},
    {')', {" #   ", "  #  ", "   # ", "   # ", "   # ", "  #  ", " #   "}},
    {'/', {"     ", "    #", "   # ", "  #  ", " #   ", "#    ", "     "}},
    {':', {"     ", " ##  ", " ##  ", "     ", " ##  ", " ##  ", "     "}},
    {'e', {"     ", "     ", " ### ", "#   #", "#####", "#    ", " ### "}},
    {'k', {"#    ", "#    ", "#  # ", "# #  ", "##   ", "# #  ", "#  # "}},
    {'d', {"    #", "    #", " ## #", "#  ##", "#   #", "#   #", " ####"}},
    {'A', {" ### ", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"}},
    {'B', {"#### ", "#   #", "#   #", "#### ", "#   #", "#   #", "#### "}},
    {'C', {" ### ", "#   #", "#    ", "#    ", "#    ", "#   #", " ### "}},
    {'D', {"###  ", "#  # ", "#   #", "#   #", "#   #", "#  # ", "###  "}},
    {'E', {"#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#####"}},
    {'F', {"#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#    "}},
    {'G', {" ### ", "#   #", "#    ", "# ###", "#   #", "#   #", " ####"}},
    {'H', {"#   #", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"}},
    {'I', {" ### ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "}},
    {'J', {"  ###", "   # ", "   # ", "   # ", "   # ", "#  # ", " ##  "}},
    {'K', {"#   #", "#  # ", "# #  ", "##   ", "# #  ", "#  # ", "#   #"}},
    {'L', {"#    ", "#    ", "#    ", "#    ", "#    ", "#    ", "#####"}},
    {'M', {"#   #", "## ##", "# # #", "# # #", "#   #", "#   #", "#   #"}},
    {'N', {"#   #", "#   #", "##  #", "# # #", "#  ##", "#   #", "#   #"}},
    {'O', {" ### ", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "}},
    {'P', {"#### ", "#   #", "#   #", "#### ", "#    ", "#    ", "#    "}},
    {'Q', {" ### ", "#   #", "#   #", "#   #", "# # #", "#  # ", " ## #"}},
    {'R', {"#### ", "#   #", "#   #", "#### ", "# #  ", "#  # ", "#   #"}},
    {'S', {" ####", "#    ", "#    ", " ### ", "    #", "    #", "#### "}},
    {'T', {"#####", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  "}},
    {'U', {"#   #", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "}},
    {'V', {"#   #", "#   #", "#   #", "#   #", "#   #", " # # ", "  #  "}},
    {'W', {"#   #", "#   #", "#   #", "# # #", "# # #", "# # #", " # # "}},
    {'X', {"#   #", "#   #", " # # ", "  #  ", " # # ", "#   #", "#   #"}},
    {'Y', {"#   #", "#   #", " # # ", "  #  ", "  #  ", "  #  ", "  #  "}},
    {'Z', {"#####", "    #", "   # ", "  #  ", " #   ", "#    ", "#####"}},
};

static const Glyph *glyph(char c) {
    for (size_t i = 0; i < sizeof font / sizeof font[0]; i++)
        if (font[i].c == c) return &font[i];
    if (c >= 'a' && c <= 'z') return glyph((char)(c - 'a' + 'A'));
    return NULL; /* space and anything else: blank */
}

// ---------------------------------------------------------------------------
// the canvas

typedef struct { int w, h; float *px; } Canvas;
typedef struct { float r, g, b; } Rgb;

static const Rgb BLACK = {0, 0, 0}, WHITE = {1, 1, 1}, GRID = {0.87f, 0.87f, 0.87f}, TEXT = {0.15f, 0.15f, 0.15f};

static void put(Canvas *c, int x, int y, Rgb col) {
    if (x < 0 || y < 0 || x >= c->w || y >= c->h) return;
    float *p = c->px + 3 * ((size_t)y * (size_t)c->w + (size_t)x);
    p[0] = col.r;
    p[1] = col.g;
    p[2] = col.b;
}

static void fill(Canvas *c, int x0, int y0, int x1, int y1, Rgb col) {
    for (int y = y0; y <= y1; y++)
        for (int x = x0; x <= x1; x++) put(c, x, y, col);
}

/* A line 2 pixels thick (Bresenham). */
static void line(Canvas *c, int x0, int y0, int x1, int y1, Rgb col) {
    int dx = abs(x1 - x0), dy = -abs(y1 - y0), sx = x0 < x1 ? 1 : -1, sy = y0 < y1 ? 1 : -1, err = dx + dy;
    for (;;) {
        put(c, x0, y0, col);
        put(c, x0 + 1, y0, col);
        put(c, x0, y0 + 1, col);
        if (x0 == x1 && y0 == y1) break;
        int e2 = 2 * err;
        if (e2 >= dy) { err += dy; x0 += sx; }
        if (e2 <= dx) { err += dx; y0 += sy; }
    }
}

static int text_w_at(const char *s, int sc) { return s[0] ? (int)strlen(s) * 6 * sc - sc : 0; }
static int text_w(const char *s) { return text_w_at(s, S); }

/* Text at scale sc with its top-left corner at (x, y). */
static void text_at(Canvas *c, int x, int y, const char *s, Rgb col, int sc) {
    for (; *s; s++, x += 6 * sc) {
        const Glyph *g = glyph(*s);
        if (!g) continue;
        for (int r = 0; r < 7; r++)
            for (int k = 0; k < 5; k++)
                if (g->r[r][k] == '#') fill(c, x + k * sc, y + r * sc, x + k * sc + sc - 1, y + r * sc + sc - 1, col);
    }
}

static void text(Canvas *c, int x, int y, const char *s, Rgb col) { text_at(c, x, y, s, col, S); }

void plot_text(float *px, int w, int h, int x, int y, const char *s, const float rgb[3]) {
    Canvas c = {w, h, px};
    text_at(&c, x, y, s, (Rgb){rgb[0], rgb[1], rgb[2]}, 1);
}

int plot_text_width(const char *s) { return text_w_at(s, 1); }

// ---------------------------------------------------------------------------
// axes and labels

typedef struct {
    int x0, y0, pw, ph;     /* plot area */
    double xlo, xhi, ylo, yhi;
    int logy;
    double ystep;           /* linear axis: tick spacing (ylo, yhi are multiples) */
} Panel;

static int px_x(const Panel *p, double x) { return p->x0 + (int)lround((x - p->xlo) / (p->xhi - p->xlo) * (p->pw - 1)); }
static int px_y(const Panel *p, double y) { return p->y0 + p->ph - 1 - (int)lround((y - p->ylo) / (p->yhi - p->ylo) * (p->ph - 1)); }

static double nice_step(double range, int target) {
    double raw = range / target, mag = pow(10, floor(log10(raw))), f = raw / mag;
    return (f < 1.5 ? 1 : f < 3 ? 2 : f < 7 ? 5 : 10) * mag;
}

/* 950, 2.5k, 200k, 1.5M */
static void fmt_count(double x, char *buf, size_t n) {
    if (fabs(x) >= 1e6) snprintf(buf, n, "%gM", x / 1e6);
    else if (fabs(x) >= 1e3) snprintf(buf, n, "%gk", x / 1e3);
    else snprintf(buf, n, "%g", x);
}

/* m * 10^e as "0.02", "5", "100" or "2e-5". */
static void fmt_pow(int m, int e, char *buf, size_t n) {
    if (e >= -3 && e <= 3) snprintf(buf, n, "%g", m * pow(10, e));
    else snprintf(buf, n, "%de%d", m, e);
}

static void ylabel(Canvas *c, const Panel *p, double y, const char *s) {
    int yy = px_y(p, y);
    for (int x = p->x0; x < p->x0 + p->pw; x++) put(c, x, yy, GRID);
    fill(c, p->x0 - 6, yy, p->x0 - 1, yy, BLACK);
    text(c, p->x0 - 10 - text_w(s), yy - 7 * S / 2, s, TEXT);
}

static void axes(Canvas *c, const Panel *p) {
    char buf[32];
    double st = nice_step(p->xhi - p->xlo, 6);
    for (double x = ceil(p->xlo / st) * st; x <= p->xhi + 1e-9 * st; x += st) {
        int xx = px_x(p, x);
        for (int y = p->y0; y < p->y0 + p->ph; y++) put(c, xx, y, GRID);
        fill(c, xx, p->y0 + p->ph, xx, p->y0 + p->ph + 5, BLACK);
        fmt_count(x, buf, sizeof buf);
        text(c, xx - text_w(buf) / 2, p->y0 + p->ph + 9, buf, TEXT);
    }
    if (p->logy) {
        int lo = (int)p->ylo, hi = (int)p->yhi, every = (hi - lo + 5) / 6;
        for (int e = lo; e <= hi; e++) {
            if ((e - lo) % every) continue;
            fmt_pow(1, e, buf, sizeof buf);
            ylabel(c, p, e, buf);
            if (hi - lo > 2 || e == hi) continue;
            for (int m = 2; m <= 5; m += 3) {
                fmt_pow(m, e, buf, sizeof buf);
                ylabel(c, p, e + log10(m), buf);
            }
        }
    } else {
        double ys = p->ystep;
        int dec = ys >= 1 ? 0 : (int)ceil(-log10(ys) - 1e-9);
        for (double y = ceil(p->ylo / ys - 1e-9) * ys; y <= p->yhi + 1e-9 * ys; y += ys) {
            snprintf(buf, sizeof buf, "%.*f", dec, y);
            ylabel(c, p, y, buf);
        }
    }
}

static void frame(Canvas *c, const Panel *p) {
    int x1 = p->x0 + p->pw, y1 = p->y0 + p->ph;
    fill(c, p->x0 - 1, p->y0 - 1, x1, p->y0 - 1, BLACK);
    fill(c, p->x0 - 1, y1, x1, y1, BLACK);
    fill(c, p->x0 - 1, p->y0 - 1, p->x0 - 1, y1, BLACK);
    fill(c, x1, p->y0 - 1, x1, y1, BLACK);
}

// ---------------------------------------------------------------------------
// one panel

/* The y value as plotted (log10 for the loss), or NAN when it cannot be. */
static double yval(double v, int logy) {
    if (!isfinite(v) || (logy && v <= 0)) return NAN;
    return logy ? log10(v) : v;
}

static void panel(Canvas *c, Panel *p, const long *step, const double *v, int n, const char *title, Rgb band, Rgb ink) {
    double lo = INFINITY, hi = -INFINITY, last = NAN;
    for (int i = 0; i < n; i++) {
        double y = yval(v[i], p->logy);
        if (isnan(y)) continue;
        lo = fmin(lo, y);
        hi = fmax(hi, y);
        last = v[i];
    }
    int have = lo <= hi;
    if (!have) { lo = 0; hi = 1; }
    if (p->logy) {
        p->ylo = floor(lo);
        p->yhi = ceil(hi);
        if (p->yhi <= p->ylo) p->yhi = p->ylo + 1;
    } else {
        if (hi - lo < 1e-6) { lo -= 1; hi += 1; }
        p->ystep = nice_step(hi - lo, 5);
        p->ylo = floor(lo / p->ystep) * p->ystep;
        p->yhi = ceil(hi / p->ystep) * p->ystep;
    }
    fill(c, p->x0, p->y0, p->x0 + p->pw - 1, p->y0 + p->ph - 1, WHITE);
    axes(c, p);
    /* per-column min, max, mean */
    double *mn = cn_malloc((size_t)p->pw * sizeof *mn), *mx = cn_malloc((size_t)p->pw * sizeof *mx);
    double *sum = cn_calloc((size_t)p->pw, sizeof *sum);
    int *cnt = cn_calloc((size_t)p->pw, sizeof *cnt);
    for (int i = 0; i < n; i++) {
        double y = yval(v[i], p->logy);
        if (isnan(y)) continue;
        int x = px_x(p, (double)step[i]) - p->x0;
        if (x < 0 || x >= p->pw) continue;
        if (!cnt[x] || y < mn[x]) mn[x] = y;
        if (!cnt[x] || y > mx[x]) mx[x] = y;
        sum[x] += y;
        cnt[x]++;
    }
    for (int x = 0; x < p->pw; x++)
        if (cnt[x]) fill(c, p->x0 + x, px_y(p, mx[x]), p->x0 + x, px_y(p, mn[x]), band);
    int px = -1, py = 0;
    for (int x = 0; x < p->pw; x++) {
        if (!cnt[x]) continue;
        int y = px_y(p, sum[x] / cnt[x]);
        if (px >= 0) line(c, px, py, p->x0 + x, y, ink);
        else put(c, p->x0 + x, y, ink);
        px = p->x0 + x;
        py = y;
    }
    free(mn); free(mx); free(sum); free(cnt);
    frame(c, p);
    text(c, p->x0, p->y0 - 12 - 7 * S, title, BLACK);
    char buf[64];
    if (have) snprintf(buf, sizeof buf, p->logy ? "LAST %.3e" : "LAST %.2f", last);
    else snprintf(buf, sizeof buf, "NO DATA");
    text(c, p->x0 + p->pw - text_w(buf), p->y0 - 12 - 7 * S, buf, ink);
}

// ---------------------------------------------------------------------------
// the plot

/* Layout of the panels (pixels): title band, x-axis label band, bottom margin, left
 * (y labels) and right margins. */
enum { top = 44, xlab = 36, bottom = 32, left = 110, right = 28 };

static Canvas blank(int w, int h) {
    Canvas c = {w, h, cn_malloc((size_t)w * (size_t)h * 3 * sizeof(float))};
    fill(&c, 0, 0, w - 1, h - 1, WHITE);
    return c;
}

static long max_x(const long *x, int n) {
    long m = 1;
    for (int i = 0; i < n; i++)
        if (x[i] > m) m = x[i];
    return m;
}

float *plot_render(const long *step, const double *loss, const double *psnr, int n, int w, int h) {
    if (w < 320) w = 320;
    if (h < 240) h = 240;
    Canvas c = blank(w, h);
    long xmax = max_x(step, n);
    int ph = (h - 2 * top - 2 * xlab - bottom) / 2;
    Panel a = {left, top, w - left - right, ph, 0, (double)xmax, 0, 1, 1, 1};
    Panel b = a;
    b.y0 = top + ph + xlab + top;
    b.logy = 0;
    panel(&c, &a, step, loss, n, "TRAIN LOSS (LOG SCALE)", (Rgb){0.72f, 0.80f, 0.95f}, (Rgb){0.10f, 0.30f, 0.75f});
    panel(&c, &b, step, psnr, n, "TRAIN PSNR (dB)", (Rgb){0.96f, 0.78f, 0.70f}, (Rgb){0.80f, 0.22f, 0.08f});
    text(&c, b.x0 + b.pw / 2 - text_w("STEP") / 2, h - bottom + 2, "STEP", BLACK);
    return c.px;
}

int plot_series(const char *png, const long *x, const double *y, int n, const char *title, const char *xlabel) {
    int w = PLOT_W, h = PLOT_H / 2;
    Canvas c = blank(w, h);
    long xmax = max_x(x, n);
    Panel p = {left, top, w - left - right, h - top - xlab - bottom, 0, (double)xmax, 0, 1, 0, 1};
    Rgb ink = {0.80f, 0.22f, 0.08f};
    panel(&c, &p, x, y, n, title, (Rgb){0.96f, 0.78f, 0.70f}, ink);
    for (int i = 0; i < n; i++) { /* a 5x5 marker at each point */
        if (!isfinite(y[i])) continue;
        int cx = px_x(&p, (double)x[i]), cy = px_y(&p, y[i]);
        fill(&c, cx - 2 < p.x0 ? p.x0 : cx - 2, cy - 2, cx + 2, cy + 2, ink);
    }
    text(&c, p.x0 + p.pw / 2 - text_w(xlabel) / 2, h - bottom + 2, xlabel, BLACK);
    int rc = img_write_png(png, w, h, 3, c.px);
    free(c.px);
    return rc;
}

int plot_curves(const char *png, const long *step, const double *loss, const double *psnr, int n, int w, int h) {
    if (w < 320 || h < 240) return cn_err(CN_EINPUT, "%s: plot size %dx%d is below 320x240", png, w, h);
    float *px = plot_render(step, loss, psnr, n, w, h);
    int rc = img_write_png(png, w, h, 3, px);
    free(px);
    return rc;
}

int plot_log(const char *csv, const char *png) {
    LogRows r;
    int rc = csvlog_read(csv, &r);
    if (rc) return rc;
    rc = plot_curves(png, r.step, r.loss, r.psnr, r.n, PLOT_W, PLOT_H);
    logrows_free(&r);
    return rc;
}
