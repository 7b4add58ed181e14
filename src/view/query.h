/* query.h - what the viewer's HTTP requests carry, parsed and checked: the raw
 * request target (path and query string, percent-decoded, bounded), a frame request
 * (a camera in the dataset's world, its intrinsics and size, a mode), and the camera
 * path JSON that `clnerf render --path FILE.json` reads. No sockets, no OpenCL, no
 * global state (HTTP threads call these concurrently): errors go to the caller's
 * buffer with the HTTP status to answer. Fuzzed by tests/fuzz/fuzz_view_request.c. */
#ifndef CLNERF_VIEW_QUERY_H
#define CLNERF_VIEW_QUERY_H

#include <stddef.h>

#define VW_TARGET_MAX 4096   /* bytes of a request target (path + query) */
#define VW_PATH_MAX 128      /* bytes of the path part */
#define VW_ARGS_MAX 24       /* query arguments */
#define VW_KEY_MAX 24        /* bytes of a key (NUL included) */
#define VW_VALUE_MAX 768     /* bytes of a decoded value (NUL included) */
#define VW_SIDE_MAX 4096     /* pixels per side of a rendered frame */
#define VW_BODY_MAX (1 << 20) /* bytes of a request body (a camera path) */
#define VW_PATH_FRAMES_MAX 10000
#define VW_CLIENT_MAX 32     /* characters of a page's id */
#define VW_ERR_MAX 160

typedef struct VwArg {
    char key[VW_KEY_MAX];
    char val[VW_VALUE_MAX];
} VwArg;

typedef struct VwTarget {
    char path[VW_PATH_MAX];  /* decoded; only [A-Za-z0-9._/-], starting with '/' */
    int nargs;
    VwArg args[VW_ARGS_MAX]; /* keys [A-Za-z0-9_], each at most once */
} VwTarget;

/* Parses the raw target "PATH[?QUERY]" (n bytes, not NUL-terminated): 0, or the HTTP
 * status to answer (400 malformed, 414 too long) with a one-line reason in err. */
int vw_parse_target(const char *raw, size_t n, VwTarget *t, char *err, size_t errsz);
/* The value of key, or NULL when absent. */
const char *vw_arg(const VwTarget *t, const char *key);

/* A pinhole camera: c2w 4x4 row-major in the dataset's world (OpenGL axes, as a
 * transforms.json), the image size, and its intrinsics in pixels at that size. */
typedef struct VwCamera {
    double c2w[16];
    int w, h;
    double fx, fy, cx, cy;
} VwCamera;

enum { VW_MODE_RGB = 0, VW_MODE_DEPTH = 1, VW_MODE_OPACITY = 2, VW_NMODE = 3 };
extern const char *const vw_mode_names[VW_NMODE]; /* "rgb", "depth", "opacity" */

#define VW_SCALE_MAX 32
typedef struct VwFrameReq {
    VwCamera cam;      /* the full-size camera */
    int mode;          /* VW_MODE_* */
    int scale;         /* 0: a preview (the server picks a divisor); 1..VW_SCALE_MAX: size / scale */
    char client[VW_CLIENT_MAX + 1]; /* the page's id ([A-Za-z0-9], 1..32): a newer request drops older ones */
    long seq;          /* the page's request number (echoed back) */
} VwFrameReq;

/* Reads a frame request from the query: c2w (16 numbers, or 12 for 3x4, comma-separated;
 * rigid), w, h (1..4096), fl_x, fl_y (> 0), cx, cy, mode (rgb|depth|opacity, default
 * rgb), scale (0..32, default 0), client, seq (default 0). 0 or 400 with err. */
int vw_parse_frame(const VwTarget *t, VwFrameReq *r, char *err, size_t errsz);
/* The query string (without '?') that vw_parse_frame reads back to r. 0, or -1 when
 * buf is too small. */
int vw_format_frame(const VwFrameReq *r, char *buf, size_t n);
/* Checks a camera: finite rigid c2w (orthonormal rotation within 1e-3, det +1, bottom
 * row 0 0 0 1, |t| < 1e6), 1 <= w, h <= VW_SIDE_MAX, finite intrinsics with 0 < f < 1e7
 * and |c| < 1e7. 0 or 400 with err naming what (prefixed by `what`). */
int vw_check_camera(const VwCamera *c, const char *what, char *err, size_t errsz);
/* The camera scaled to w' x h' (intrinsics scaled per axis). */
void vw_camera_resize(const VwCamera *c, int w, int h, VwCamera *out);

/* A camera path: {"format": "clnerf-camera-path", "version": 1, "keyframes": true|false,
 * "frames": [{"c2w": [[4 rows of 4 numbers]], "w": W, "h": H, "fl_x": F, "fl_y": F,
 * "cx": CX, "cy": CY}, ...]} (1..VW_PATH_FRAMES_MAX frames, each checked as above).
 * Parses n bytes; *frames is malloc'd (the caller frees it). 0 or 400 with err. */
int vw_parse_path(const char *body, size_t n, VwCamera **frames, int *nframes, int *keyframes, char *err,
                  size_t errsz);
/* The JSON text of a path (malloc'd, NUL-terminated), or NULL on allocation failure. */
char *vw_format_path(const VwCamera *frames, int nframes, int keyframes);
/* A saved path's name: 1..64 of [A-Za-z0-9_-]. */
int vw_path_name_ok(const char *name);

#endif
