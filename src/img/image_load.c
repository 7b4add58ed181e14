/* image_load.c - image.h for the clnerf binary and its tests: OpenImageIO is loaded at
 * the first image call, not when the process starts.
 *
 * Debian's OpenImageIO pulls in 261 shared libraries (OpenCV, DCMTK, FFmpeg, libheif,
 * ...), 172 of them linked with BIND_NOW, so linking it at start cost every command
 * 0.3-0.5 s in the dynamic linker (an empty main linked with it: 0.29 s here) before
 * main() ran: `clnerf --version`, `devices`, `bench` and every error that comes before an
 * image. The shim over it (image.cpp) is built as a shared module, embedded in the
 * binary as the kernels are (build/img_embed.c), and at the first call written to an
 * anonymous file (memfd; a temporary file where that fails) and dlopen'ed with
 * RTLD_LOCAL. The module takes cn_err & co from the binary (src/img/exports.list is
 * the binary's dynamic symbol list). A module that cannot be loaded (OpenImageIO
 * absent) is a one-line runtime error at that call. */
#define _GNU_SOURCE
#include "image.h"

#include <dlfcn.h>
#include <errno.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#include "../util/util.h"

struct EmbeddedImgModule { const char *name; const unsigned char *data; unsigned int len; };
extern const struct EmbeddedImgModule clnerf_embedded_imgmods[];

static struct {
    int (*read)(const char *, Image *);
    int (*probe)(const char *, int *, int *, int *);
    int (*write_png)(const char *, int, int, int, const float *);
    int (*write_float)(const char *, int, int, int, const float *);
    int (*downscale)(const Image *, int, Image *);
} F;
static char g_fail[1300];
static pthread_once_t g_once = PTHREAD_ONCE_INIT;

static int write_all(int fd, const unsigned char *p, size_t n) {
    while (n) {
        ssize_t k = write(fd, p, n);
        if (k < 0 && errno == EINTR) continue;
        if (k <= 0) return -1;
        p += k;
        n -= (size_t)k;
    }
    return 0;
}

/* RTLD_DEEPBIND: OpenImageIO's libraries resolve their symbols in their own scope first
 * (as when they were linked at start), not after the binary's 28 libraries: `clnerf info`
 * on lego_400 0.31-0.34 s without it, 0.27-0.28 with (0.26 linked at start). The
 * sanitizer runtimes refuse it (their interceptors must come first). */
#if defined(__SANITIZE_ADDRESS__)
#define MODULE_FLAGS (RTLD_NOW | RTLD_LOCAL)
#else
#define MODULE_FLAGS (RTLD_NOW | RTLD_LOCAL | RTLD_DEEPBIND)
#endif

/* The module's bytes written to fd (path names it), then dlopen'ed; NULL with err set. */
static void *load_from(int fd, const char *path, const struct EmbeddedImgModule *m, char *err, size_t n) {
    void *h = NULL;
    if (write_all(fd, m->data, m->len) != 0) snprintf(err, n, "writing %u bytes to %s: %s", m->len, path, strerror(errno));
    else if (!(h = dlopen(path, MODULE_FLAGS))) snprintf(err, n, "%s", dlerror());
    return h;
}

/* The module from an anonymous file (memfd, by its /proc/self/fd path), else from a
 * temporary file in $TMPDIR (unlinked once loaded: the mapping stays). NULL with g_fail
 * set when neither loads. */
static void *open_module(const struct EmbeddedImgModule *m) {
    char path[256], e1[600] = "", e2[600] = "";
    void *h = NULL;
    int fd = memfd_create("clnerf-oiio", MFD_CLOEXEC);
    if (fd >= 0) {
        snprintf(path, sizeof path, "/proc/self/fd/%d", fd);
        h = load_from(fd, path, m, e1, sizeof e1);
        close(fd);
        if (h) return h;
    } else {
        snprintf(e1, sizeof e1, "memfd_create: %s", strerror(errno));
    }
    const char *dir = getenv("TMPDIR");
    snprintf(path, sizeof path, "%s/clnerf-oiio-XXXXXX", dir && *dir ? dir : "/tmp");
    if ((fd = mkstemp(path)) < 0) {
        snprintf(e2, sizeof e2, "%s: %s", path, strerror(errno));
    } else {
        h = load_from(fd, path, m, e2, sizeof e2);
        unlink(path);
        close(fd);
    }
    if (!h && !strcmp(e1, e2)) snprintf(g_fail, sizeof g_fail, "%s", e1); /* (the same reason twice) */
    else if (!h) snprintf(g_fail, sizeof g_fail, "%s; from a temporary file: %s", e1, e2);
    return h;
}

static void *sym(void *h, const char *name) {
    void *p = dlsym(h, name);
    if (!p && !g_fail[0]) snprintf(g_fail, sizeof g_fail, "the module has no %s", name);
    return p;
}

static void load_module(void) {
    void *h = open_module(&clnerf_embedded_imgmods[0]);
    if (!h) return;
    void *p[5] = {sym(h, "img_read"), sym(h, "img_probe"), sym(h, "img_write_png"), sym(h, "img_write_float"),
                  sym(h, "img_downscale")};
    for (int i = 0; i < 5; i++)
        if (!p[i]) return;
    /* (POSIX: a dlsym result converts to a function pointer) */
    memcpy(&F.probe, &p[1], sizeof p[1]);
    memcpy(&F.write_png, &p[2], sizeof p[2]);
    memcpy(&F.write_float, &p[3], sizeof p[3]);
    memcpy(&F.downscale, &p[4], sizeof p[4]);
    memcpy(&F.read, &p[0], sizeof p[0]); /* last: F.read set means all are */
}

/* 0 once the module is loaded, else CN_ERUNTIME with the reason (every call). */
static int ready(void) {
    pthread_once(&g_once, load_module);
    if (F.read) return 0;
    return cn_err(CN_ERUNTIME, "cannot load OpenImageIO (clnerf's image module): %s", g_fail);
}

int img_read(const char *path, Image *out) {
    int rc = ready();
    return rc ? rc : F.read(path, out);
}

int img_probe(const char *path, int *w, int *h, int *c) {
    int rc = ready();
    return rc ? rc : F.probe(path, w, h, c);
}

/* (as image.cpp's: the pixels are the binary's malloc, cn_malloc's) */
void img_free(Image *im) {
    if (!im) return;
    free(im->px);
    memset(im, 0, sizeof *im);
}

int img_write_png(const char *path, int w, int h, int c, const float *px) {
    int rc = ready();
    return rc ? rc : F.write_png(path, w, h, c, px);
}

int img_write_float(const char *path, int w, int h, int c, const float *px) {
    int rc = ready();
    return rc ? rc : F.write_float(path, w, h, c, px);
}

int img_downscale(const Image *in, int factor, Image *out) {
    int rc = ready();
    return rc ? rc : F.downscale(in, factor, out);
}
